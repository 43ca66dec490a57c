//! The bounded fuzz run of CI: every target, 2000 inputs each, no panic, and no input asking
//! for more than 256 MB in one allocation. The long run is `fg-fuzz` (see the README).

use fg_fuzz::{run, TARGETS};

#[test]
fn every_target_survives_its_bounded_run() {
    for t in TARGETS {
        let r = run(t, 2000, 1, |_| {});
        assert!(
            r.panics.is_empty(),
            "{}: {:?}",
            t.name,
            r.panics.first().map(|p| &p.0)
        );
        assert!(r.accepted > 0 && r.rejected > 0, "{}: {r:?}", t.name);
        assert!(
            r.largest_allocation < 256 << 20,
            "{}: {} bytes",
            t.name,
            r.largest_allocation
        );
    }
}
