//! SAC update rate, policy inference (one actor, a median of seven), paper networks, batch 100, one thread, and
//! one environment step:
//! `cargo bench -p spacebot-rl --bench main`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use spacebot_dyn::RobotState;
use spacebot_rl::{
    ActorModel, EnvConfig, Environment, FixedEpisode, Interface, ModelPolicy, NullSpaceEnv, ReplayBuffer, Sac,
    SacConfig, StateKind, observation_scale,
};

fn buffer() -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(14, 3, 10_000);
    for i in 0..5_000 {
        let x = i as f32 * 0.001;
        let obs: Vec<f32> = (0..14).map(|k| (x * 3.0 + k as f32).sin()).collect();
        buffer.push(&obs, &[x.sin(), -x.cos(), 0.5], -x.sin(), &obs, i % 50 == 49).expect("fits");
    }
    buffer
}

fn sac(c: &mut Criterion) {
    let buffer = buffer();
    let mut learner = Sac::new(14, 3, SacConfig::default(), 0).expect("valid");
    // Throughput in floating-point operations: criterion's "elem/s" of these two read as FLOP/s, and
    // their ratio is the share of one core's single-precision matrix peak an update reaches.
    let mut group = c.benchmark_group("flops");
    group.throughput(Throughput::Elements(learner.update_flops()));
    group.bench_function("sac update (hand-written), batch 100", |b| b.iter(|| learner.update(&buffer).expect("ok")));
    let n = 1024;
    let x = faer::Mat::<f32>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let y = faer::Mat::<f32>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut z = faer::Mat::<f32>::zeros(n, n);
    group.throughput(Throughput::Elements(2 * (n as u64).pow(3)));
    group.sample_size(10);
    group.bench_function("sgemm 1024 x 1024 x 1024 (faer, one thread): the peak", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(
                z.as_mut(),
                faer::Accum::Replace,
                x.as_ref(),
                y.as_ref(),
                1.0f32,
                faer::Par::Seq,
            );
            black_box(z[(0, 0)])
        })
    });
    group.finish();
    #[cfg(feature = "candle")]
    {
        let mut reference = spacebot_rl::reference::CandleSac::new(14, 3, SacConfig::default(), 0).expect("valid");
        let mut group = c.benchmark_group("reference");
        group.sample_size(20);
        group.bench_function("sac update (candle reference), batch 100", |b| {
            b.iter(|| reference.update(&buffer).expect("ok"))
        });
        group.finish();
    }
    let mut action = [0.0f32; 3];
    let obs = [0.1f32; 14];
    c.bench_function("Sac::act deterministic, one state", |b| {
        b.iter(|| learner.act(black_box(&obs), true, &mut action).expect("ok"))
    });
    let model = ActorModel::new(
        learner.actor().clone(),
        Interface::paper(3),
        observation_scale(3, 0.1745, 0.1, StateKind::Paper),
        0.1745,
        Default::default(),
    )
    .expect("valid");
    let mut policy = ModelPolicy::new(&model, "bench");
    let state: Vec<f64> = (0..14).map(|k| (k as f64 * 0.3).sin() * 0.05).collect();
    c.bench_function("ModelPolicy inference (deployed actor), one state", |b| {
        b.iter(|| policy.action(black_box(&state), &mut action).expect("ok"))
    });
    // The median of seven actors (the size of `models/beyond/median7-random-init`).
    let members: Vec<ActorModel> = (0..7)
        .map(|seed| {
            let net = Sac::new(14, 3, SacConfig::default(), seed).expect("valid");
            ActorModel::new(
                net.actor().clone(),
                Interface::paper(3),
                model.info().observation_scale.clone(),
                0.1745,
                Default::default(),
            )
            .expect("valid")
        })
        .collect();
    let mut ensemble = ModelPolicy::from_members(&members, "bench").expect("agree");
    c.bench_function("ModelPolicy inference (median of 7 actors), one state", |b| {
        b.iter(|| ensemble.action(black_box(&state), &mut action).expect("ok"))
    });
}

/// One RL environment step (mode (b), 4 RK4 sub-steps, a collision check per sub-step, all `p_i`, the
/// reward and the observation) of the paper's robot, with one obstacle 0.01 m below the base (inside
/// `d_s`, so no step ends the episode by success) and a null-space action whose sign flips every 10
/// steps; then with nine more obstacles farther out. An episode is truncated after 600 steps and reset,
/// one step in 600.
fn env_step(c: &mut Criterion) {
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    // One obstacle, and ten: the same one and nine more on an arc 0.25-0.45 m from the base.
    let near = Vector2::new(-0.2, -0.065);
    let arc = (0..9).map(|k| {
        let (r, a) = (0.25 + 0.025 * k as f64, -1.2 + 0.3 * k as f64);
        Vector2::new(-0.2 + r * a.cos(), r * a.sin())
    });
    for obstacles in [vec![near], std::iter::once(near).chain(arc).collect()] {
        let count = obstacles.len();
        let source = FixedEpisode::hold(state.clone(), obstacles);
        let mut env = NullSpaceEnv::new(EnvConfig::default(), source).expect("valid environment");
        let mut obs = vec![0.0; env.observation_len()];
        env.reset(0, &mut obs).expect("valid episode");
        let mut k = 0usize;
        let name = format!("env step (paper, mode (b), 4 sub-steps, {count} obstacle(s))");
        c.bench_function(&name, |b| {
            b.iter(|| {
                let sign = if (k / 10) & 1 == 0 { 1.0 } else { -1.0 };
                k += 1;
                let t = env.step(black_box(&[0.3 * sign, -0.2 * sign, 0.1 * sign]), &mut obs).expect("valid step");
                if t.terminated || t.truncated {
                    env.reset(0, &mut obs).expect("valid episode");
                }
                black_box(obs[0])
            })
        });
    }
}

criterion_group!(benches, sac, env_step);
criterion_main!(benches);
