//! The alarm latch: raised from the start, at once on any verdict, and
//! falling only after `CLEAR_CYCLES` cycles with the tip inside by the margin.

use estimator_core::{AlarmLatch, Settings, alarm::CLEAR_CYCLES};

fn run(latch: &mut AlarmLatch, cycles: u16, verdict: bool, tip_mm: f32) -> bool {
    let settings = Settings::<f32>::default();
    let mut raised = latch.is_raised();
    for _ in 0..cycles {
        raised = latch.update(verdict, tip_mm, &settings);
    }
    raised
}

#[test]
fn raised_until_enough_safe_cycles() {
    let mut latch = AlarmLatch::default();
    assert!(latch.is_raised());
    assert!(run(&mut latch, CLEAR_CYCLES - 1, false, 0.5));
    assert!(!run(&mut latch, 1, false, 0.5));
    // Once down, a safe tip keeps it down.
    assert!(!run(&mut latch, 100, false, 1.44));
}

#[test]
fn any_verdict_raises_it_at_once_and_restarts_the_count() {
    let mut latch = AlarmLatch::default();
    run(&mut latch, CLEAR_CYCLES, false, 0.5);
    assert!(run(&mut latch, 1, true, 0.5));
    assert!(run(&mut latch, CLEAR_CYCLES - 1, false, 0.5));
    assert!(!run(&mut latch, 1, false, 0.5));
}

#[test]
fn inside_the_radius_but_not_by_the_margin_does_not_clear() {
    let radius = Settings::<f32>::default().admissible_radius_mm;
    let margin = Settings::<f32>::default().clear_margin_mm;
    let mut latch = AlarmLatch::default();
    assert!(run(&mut latch, 1000, false, radius - margin * 0.5));
    assert!(run(&mut latch, 1000, false, f32::NAN));
    // A cycle at the boundary restarts the count.
    run(&mut latch, CLEAR_CYCLES - 1, false, 0.5);
    run(&mut latch, 1, false, radius);
    assert!(run(&mut latch, CLEAR_CYCLES - 1, false, 0.5));
    assert!(!run(&mut latch, 1, false, 0.5));
}

#[test]
fn a_lowered_latch_still_rises_at_once_and_holds() {
    let mut latch = AlarmLatch::lowered();
    assert!(!latch.is_raised());
    assert!(!run(&mut latch, 5, false, 0.5));
    assert!(run(&mut latch, 1, true, 0.5));
    assert!(run(&mut latch, CLEAR_CYCLES - 1, false, 0.5));
    assert!(!run(&mut latch, 1, false, 0.5));
}
