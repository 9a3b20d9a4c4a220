//! The curriculum's walk of the start configuration: reflection at the joint limits.

use spacebot_planner::episodes::reflect_into;

#[test]
fn reflection_folds_overshoot_back_inside() {
    assert_eq!(reflect_into(0.5, 0.0, 1.0), 0.5);
    assert!((reflect_into(1.2, 0.0, 1.0) - 0.8).abs() < 1e-15);
    assert!((reflect_into(-0.3, 0.0, 1.0) - 0.3).abs() < 1e-15);
    assert_eq!(reflect_into(5.0, 0.0, 1.0), 0.0);
    // A walk from the limit leaves it: never parked at the bound.
    let mut x = 1.0;
    let mut at_bound = 0;
    for k in 0..1000 {
        x = reflect_into(x + 0.2 * ((k as f64 * 0.7).sin()), 0.0, 1.0);
        at_bound += usize::from(x == 0.0 || x == 1.0);
    }
    assert!(at_bound < 5, "{at_bound} steps at a bound");
}
