//! Independent jobs on a few threads: each thread takes the next job until none is left or one
//! has failed; the results come back in the jobs' order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// `f` on every job, `threads` at a time; the first error (in the jobs' order) stops the rest
/// from starting and is returned.
pub fn map<T: Sync, R: Send, E: Send>(
    jobs: &[T],
    threads: usize,
    f: impl Fn(usize, &T) -> Result<R, E> + Sync,
) -> Result<Vec<R>, E> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<R, E>)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(k) else { break };
                    let r = f(k, job);
                    let failed = r.is_err();
                    results
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((k, r));
                    if failed {
                        next.store(jobs.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(k, _)| *k);
    results.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_order_and_an_error_stops_the_rest() {
        let jobs: Vec<u32> = (0..50).collect();
        let out: Result<Vec<u32>, ()> = map(&jobs, 3, |_, j| Ok(j * 2));
        assert_eq!(out.unwrap(), jobs.iter().map(|j| j * 2).collect::<Vec<_>>());
        let started = AtomicUsize::new(0);
        let out = map(&jobs, 1, |k, _| {
            started.fetch_add(1, Ordering::Relaxed);
            if k == 5 { Err(k) } else { Ok(k) }
        });
        assert_eq!(out, Err(5));
        assert_eq!(
            started.load(Ordering::Relaxed),
            6,
            "no job starts after the failure"
        );
    }
}
