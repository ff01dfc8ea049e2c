//! One world shared by several holders: the robot and tracker simulators behind the device
//! protocols (the simulation crate's seam) and the experiments that set it up and read its
//! truth. Time only moves forward: [`SharedWorld::advanced`] never takes the world back.

use std::sync::{Arc, Mutex, MutexGuard};

use otodrill_devices::TimeUs;

use crate::world::World;

/// A handle on a world that several simulators share.
#[derive(Debug, Clone)]
pub struct SharedWorld(Arc<Mutex<World>>);

impl SharedWorld {
    pub fn new(world: World) -> Self {
        Self(Arc::new(Mutex::new(world)))
    }

    /// The world, for set-up and inspection (a poisoned lock still holds a usable world).
    pub fn lock(&self) -> MutexGuard<'_, World> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The world, advanced to `now` first if it is behind.
    pub fn advanced(&self, now: TimeUs) -> MutexGuard<'_, World> {
        let mut w = self.lock();
        if now > w.now() {
            w.advance_to(now);
        }
        w
    }
}
