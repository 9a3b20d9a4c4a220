//! One control step (propagation in both modes plus all distances) does not allocate.

use std::alloc::{GlobalAlloc, Layout, System};
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};

/// Counts every allocation of this test binary.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: defers to the system allocator; only a counter is added.
#[allow(unsafe_code)] // A counting global allocator is the only way to observe allocations.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_control_step_with_distances_does_not_allocate() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let obstacles: Vec<Obstacle> =
        (0..10).map(|i| Obstacle::new(Vector2::new(-0.1 + 0.02 * i as f64, 0.05), 0.005).unwrap()).collect();
    let mut prop = Propagator::new(&robot, PropagationConfig::default());
    let mut jac = GeneralizedJacobian::new(&robot);
    let mut clearances = Clearances::new(&robot);
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let phi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    let qdot = JointVector::from_vec(vec![0.05, 0.02, -0.03]);
    jac.update(&robot, &state).unwrap();
    let x0 = jac.frames().end_effector;
    let mut collided = false;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..50 {
        prop.step(
            &robot,
            &mut state,
            Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &phi },
            0.1,
            |sub| {
                collided |= geometry.any_collision(sub.frames, &obstacles);
                ControlFlow::Continue(())
            },
        )
        .unwrap();
        prop.step(&robot, &mut state, Command::JointVelocity(&qdot), 0.1, |_| ControlFlow::Continue(())).unwrap();
        jac.update(&robot, &state).unwrap();
        geometry.compute(jac.frames(), &obstacles, &mut clearances).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "the hot loop allocated {} times", after - before);
    // The loop did real work.
    assert!(clearances.min_clearance().is_finite());
    let _ = collided;
}
