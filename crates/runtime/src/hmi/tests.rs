use super::*;

fn event(kind: u16, code: u16, value: i32) -> Vec<u8> {
    let mut r = vec![0u8; 16]; // timeval, unused
    r.extend_from_slice(&kind.to_le_bytes());
    r.extend_from_slice(&code.to_le_bytes());
    r.extend_from_slice(&value.to_le_bytes());
    r
}

fn insertion() -> Insertion {
    Insertion {
        depth_mm: -5.0,
        min_mm: -5.0,
        max_mm: 37.0,
        max_speed_mm_s: 1.0,
    }
}

#[test]
fn no_input_no_motion_and_the_speed_is_limited() {
    let mut ins = insertion();
    assert_eq!(
        ins.step(
            &HmiInput {
                held: false,
                advance_mm: 3.0
            },
            0.012
        ),
        -5.0
    );
    let d = ins.step(
        &HmiInput {
            held: true,
            advance_mm: 3.0,
        },
        0.012,
    );
    assert!((d - (-5.0 + 0.012)).abs() < 1e-12, "1 mm/s for 12 ms: {d}");
    assert_eq!(
        ins.step(
            &HmiInput {
                held: true,
                advance_mm: f64::NAN
            },
            0.012
        ),
        d
    );
    for _ in 0..10_000 {
        ins.step(
            &HmiInput {
                held: true,
                advance_mm: 1.0,
            },
            0.012,
        );
    }
    assert_eq!(ins.depth_mm, 37.0, "never beyond the target's depth");
}

#[test]
fn the_trackball_advances_only_while_its_button_is_held() {
    let mut d = EvdevDecoder::new(0.01);
    let mut bytes = event(EV_REL, REL_Y, 5);
    bytes.extend(event(0, 0, 0)); // SYN_REPORT
    d.feed(&bytes);
    assert_eq!(
        d.take(),
        HmiInput {
            held: false,
            advance_mm: 0.0
        },
        "rolling without the button"
    );
    let mut bytes = event(EV_KEY, BTN_LEFT, 1);
    bytes.extend(event(EV_REL, REL_Y, 7));
    bytes.extend(event(EV_REL, 0, 30)); // REL_X is ignored
    // Delivered in odd chunks, as a read may split records.
    d.feed(&bytes[..30]);
    d.feed(&bytes[30..]);
    let i = d.take();
    assert!(i.held && (i.advance_mm - 0.07).abs() < 1e-12, "{i:?}");
    d.feed(&event(EV_KEY, BTN_LEFT, 0));
    d.feed(&event(EV_REL, REL_Y, 9));
    assert!(!d.take().held);
}

fn keyboard() -> KeyboardDecoder {
    KeyboardDecoder::new(KeyboardConfig {
        press_hold_us: 700_000,
        repeat_hold_us: 100_000,
        speed_mm_s: 0.5,
        speed_step_mm_s: 0.25,
        max_speed_mm_s: 1.0,
    })
}

#[test]
fn keys_hold_to_run_with_release_timeouts() {
    let mut k = keyboard();
    assert_eq!(k.input(TimeUs(0), 0.012), HmiInput::default(), "no key");
    k.feed(TimeUs(0), b"j");
    let i = k.input(TimeUs(10_000), 0.01);
    assert!(i.held && (i.advance_mm - 0.005).abs() < 1e-12, "{i:?}");
    assert!(k.input(TimeUs(700_000), 0.01).held, "a press holds 700 ms");
    assert!(!k.input(TimeUs(700_001), 0.01).held);
    k.feed(TimeUs(1_000_000), b"j");
    k.feed(TimeUs(1_500_000), b"j"); // the first repeat, after the initial delay
    assert!(k.input(TimeUs(1_600_000), 0.01).held);
    assert!(
        !k.input(TimeUs(1_600_001), 0.01).held,
        "a repeat holds 100 ms"
    );
    k.feed(TimeUs(2_000_000), b"\x1b[A"); // arrow up: back
    let i = k.input(TimeUs(2_010_000), 0.01);
    assert!((i.advance_mm + 0.005).abs() < 1e-12, "{i:?}");
    k.feed(TimeUs(3_000_000), b"j \x1b[");
    assert!(
        !k.input(TimeUs(3_000_000), 0.01).held,
        "space releases at once"
    );
    k.feed(TimeUs(3_010_000), b"B");
    assert!(
        k.input(TimeUs(3_010_000), 0.01).held,
        "an escape sequence split over two reads"
    );
}

#[test]
fn a_change_of_direction_is_a_new_press() {
    let mut k = keyboard();
    k.feed(TimeUs(0), b"jj");
    k.feed(TimeUs(50_000), b"k");
    assert!(
        k.input(TimeUs(600_000), 0.01).held,
        "k pressed, not repeated"
    );
}

#[test]
fn plus_and_minus_set_the_speed_within_its_bounds() {
    let mut k = keyboard();
    k.feed(TimeUs(0), b"++++");
    assert_eq!(k.speed_mm_s(), 1.0);
    k.feed(TimeUs(0), b"------");
    assert_eq!(k.speed_mm_s(), 0.25, "never stopped by the speed keys");
    k.feed(TimeUs(0), b"=j");
    let i = k.input(TimeUs(0), 0.1);
    assert!((i.advance_mm - 0.05).abs() < 1e-12, "{i:?}");
}

#[test]
fn quit_keys_are_never_swallowed() {
    for bytes in [
        &b"\x03"[..],
        b"q",
        b"\x04",
        b"\x1b\x03",
        b"\x1b[1;\x03",
        b"\x1bq",
    ] {
        let mut k = keyboard();
        k.feed(TimeUs(0), b"j");
        k.feed(TimeUs(10_000), bytes);
        assert!(k.wants_to_quit(), "{bytes:?}");
        k.feed(TimeUs(20_000), b"j");
        assert!(
            !k.input(TimeUs(20_000), 0.01).held,
            "quit latches: {bytes:?}"
        );
    }
}

#[test]
fn other_escape_sequences_are_ignored() {
    let mut k = keyboard();
    k.feed(TimeUs(0), b"\x1b[1;5B\x1b[C\x1bOB");
    let i = k.input(TimeUs(0), 0.01);
    assert!(
        i.held && i.advance_mm > 0.0,
        "only the SS3 arrow moves: {i:?}"
    );
    assert!(!k.wants_to_quit());
}

#[test]
fn a_dropped_events_report_lets_go() {
    let mut d = EvdevDecoder::new(0.01);
    d.feed(&event(EV_KEY, BTN_LEFT, 1));
    d.feed(&event(EV_SYN, SYN_DROPPED, 0));
    d.feed(&event(EV_REL, REL_Y, 4));
    assert_eq!(d.take(), HmiInput::default());
}

#[test]
fn a_script_holds_between_its_times() {
    let s = [ScriptSegment {
        from: TimeUs(1_000_000),
        until: TimeUs(2_000_000),
        speed_mm_s: 0.5,
    }];
    assert_eq!(scripted(&s, TimeUs(500_000), 0.012), HmiInput::default());
    let i = scripted(&s, TimeUs(1_500_000), 0.012);
    assert!(i.held && (i.advance_mm - 0.006).abs() < 1e-12);
}
