//! `TickOrder`, the receivers' duplicate and reorder filter, against its one-line rule.

use super::*;

/// `TickOrder` accepts a tick exactly when it exceeds the last accepted one since the last reset.
#[test]
fn tick_order_accepts_exactly_the_increasing_ticks() {
    // None: the producer restarted (reset); Some(d): the next tick is the last one seen plus d.
    let ops = proptest::collection::vec(
        prop_oneof![1 => Just(None), 12 => (-3i64..=3).prop_map(Some)],
        1..60,
    );
    let counts = RefCell::new([0u64; 2]);
    runner(2_000)
        .run(&ops, |ops| {
            let mut order = TickOrder::default();
            let mut last: Option<u64> = None;
            let mut seen = 1_000u64;
            for op in ops {
                let Some(d) = op else {
                    order.reset();
                    last = None;
                    continue;
                };
                seen = seen.saturating_add_signed(d);
                let expect = last.is_none_or(|l| seen > l);
                let got = order.accept(seen);
                prop_assert_eq!(got.is_ok(), expect, "tick {} after {:?}", seen, last);
                if expect {
                    last = Some(seen);
                }
                prop_assert_eq!(order.last(), last);
                counts.borrow_mut()[got.is_ok() as usize] += 1;
            }
            Ok(())
        })
        .unwrap();
    let [refused, accepted] = counts.into_inner();
    eprintln!("tick order: {accepted} ticks accepted, {refused} refused");
    assert!(
        accepted > 1_000 && refused > 1_000,
        "{accepted} / {refused}"
    );
}
