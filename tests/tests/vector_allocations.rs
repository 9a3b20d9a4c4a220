//! One step of the vector environment, on two threads, allocates nothing while no episode starts. Its
//! own test binary: the counter counts every thread's allocations, so no other test may run beside it.

use spacebot_planner::episodes::Distribution;
use spacebot_rl::{ActionKind, DistributionSource, EnvConfig, StateKind, VectorEnv};
use spacebot_tests::alloc::{Counting, all_allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_vector_step_on_two_threads_does_not_allocate_planar_or_spatial() {
    for (state, action) in [(StateKind::Paper, ActionKind::Joint), (StateKind::NullSpaceMotion, ActionKind::NullSpeed)]
    {
        let config = EnvConfig { state, action, ..EnvConfig::default() };
        let source = DistributionSource { distribution: Distribution::Free, obstacles: 1 };
        let mut vector = VectorEnv::new(&config, source, 8, 2).unwrap();
        vector.reset(Some(0)).unwrap();
        // Standing still never collides and never clears a static scene: no episode ends in 50 steps
        // of a 600-step budget, so no step resets.
        let actions = vec![0.0; 8 * vector.action_len()];
        vector.step(&actions).unwrap();
        let before = all_allocations();
        for _ in 0..50 {
            let out = vector.step(&actions).unwrap();
            assert!(out.reset.iter().all(|r| !r));
        }
        let after = all_allocations();
        assert_eq!(after - before, 0, "{state:?}: {} allocations in 50 vector steps", after - before);
    }
    // In the same test: the counter counts every thread's allocations, so no other test may run beside.
    a_spatial_vector_step_on_two_threads_does_not_allocate();
}

/// The same for a spatial robot (spacebot7, `near-start`).
fn a_spatial_vector_step_on_two_threads_does_not_allocate() {
    use spacebot_planner::kind::Spatial;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/spacebot7.urdf");
    let description = spacebot_dyn::spatial::urdf::load_urdf(&path, None).unwrap();
    let config = EnvConfig::<Spatial> { state: StateKind::NullSpaceMargins, ..EnvConfig::with_robot(description) };
    let source = DistributionSource { distribution: Distribution::NearStart, obstacles: 1 };
    let mut vector = VectorEnv::<Spatial>::new(&config, source, 4, 2).unwrap();
    vector.reset(Some(0)).unwrap();
    let actions = vec![0.0; 4 * vector.action_len()];
    vector.step(&actions).unwrap();
    let before = all_allocations();
    for _ in 0..50 {
        let out = vector.step(&actions).unwrap();
        assert!(out.reset.iter().all(|r| !r));
    }
    let after = all_allocations();
    assert_eq!(after - before, 0, "{} allocations in 50 spatial vector steps", after - before);
}
