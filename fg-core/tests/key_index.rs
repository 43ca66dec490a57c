//! `KeyIndex` against a hash map, under random inserts, removals and lookups: sequential
//! steps, far-apart steps, several robots and plain keys, and a sliding window.

use std::collections::HashMap;

use fg_core::{Key, KeyIndex};
use proptest::prelude::*;

fn key(kind: u8, robot: u16, step: u64) -> Key {
    match kind {
        0 => Key::plain(step).unwrap(),
        1 => Key::new('x', robot, step).unwrap(),
        _ => Key::symbol('l', step).unwrap(),
    }
}

fn step() -> impl Strategy<Value = u64> {
    prop_oneof![
        0u64..200,
        0u64..5,
        (1u64 << 39)..(1u64 << 39) + 3,
        Just((1u64 << 40) - 1)
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn behaves_as_a_map(ops in proptest::collection::vec((0u8..4, 0u8..3, 0u16..3, step(), 0usize..1000), 0..400)) {
        let mut index = KeyIndex::default();
        let mut model: HashMap<Key, usize> = HashMap::new();
        for (op, kind, robot, s, pos) in ops {
            let k = key(kind, robot, s);
            match op {
                0 | 1 => {
                    index.insert(k, pos);
                    model.insert(k, pos);
                }
                2 => prop_assert_eq!(index.remove(&k), model.remove(&k)),
                _ => prop_assert_eq!(index.get(&k), model.get(&k).copied()),
            }
            prop_assert_eq!(index.len(), model.len());
        }
        for (k, p) in &model {
            prop_assert_eq!(index.get(k), Some(*p));
        }
    }
}

#[test]
fn a_sliding_window_stays_small_and_exact() {
    let mut index = KeyIndex::default();
    for s in 0..100_000u64 {
        index.insert(Key::pose(1, s), s as usize);
        if s >= 10 {
            assert_eq!(index.remove(&Key::pose(1, s - 10)), Some(s as usize - 10));
        }
    }
    assert_eq!(index.len(), 10);
    assert_eq!(index.get(&Key::pose(1, 99_995)), Some(99_995));
    assert_eq!(index.get(&Key::pose(1, 5)), None);
}
