"""A CleanRL-style SAC loop (one file, no framework) on spacebot's vector environment: 16
environments stepped in Rust per call, next-step autoreset handled as Gymnasium 1.x defines it (the
transition into an autoreset step is not stored).

    python python/examples/cleanrl_sac_vector.py --total-steps 20000

Needs torch. Prints the mean return of finished episodes every 1,000 vector steps, then evaluates
the deterministic actor on 100 development episodes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import spacebot


class Actor(nn.Module):
    def __init__(self, obs: int, act: int, scale: np.ndarray, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.mean, self.log_std = nn.Linear(hidden, act), nn.Linear(hidden, act)
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x):
        h = self.net(x * self.scale)
        return self.mean(h), self.log_std(h).clamp(-20, 2)

    def sample(self, x):
        mean, log_std = self(x)
        normal = torch.distributions.Normal(mean, log_std.exp())
        u = normal.rsample()
        a = torch.tanh(u)
        log_prob = (normal.log_prob(u) - torch.log(1 - a.pow(2) + 1e-6)).sum(-1)
        return a, log_prob, torch.tanh(mean)


class Critic(nn.Module):
    def __init__(self, obs: int, act: int, scale: np.ndarray, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs + act, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1)
        )
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x, a):
        return self.net(torch.cat([x * self.scale, a], -1)).squeeze(-1)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--total-steps", type=int, default=20_000, help="environment steps over all environments")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--learning-starts", type=int, default=1_000)
    p.add_argument("--batch-size", type=int, default=100)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    envs = spacebot.NullSpaceVectorEnv(num_envs=args.num_envs)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    # The fixed input scale of SPEC section 5 (joint angles over pi, rates over phi_max, p_i over the range).
    scale = np.concatenate([np.full(3, 1 / np.pi), np.full(3, 1 / np.radians(10)), np.full(obs_dim - 6, 10.0)])
    actor, q1, q2 = Actor(obs_dim, act_dim, scale), Critic(obs_dim, act_dim, scale), Critic(obs_dim, act_dim, scale)
    q1_target, q2_target = Critic(obs_dim, act_dim, scale), Critic(obs_dim, act_dim, scale)
    q1_target.load_state_dict(q1.state_dict())
    q2_target.load_state_dict(q2.state_dict())
    q_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=1e-3)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    log_alpha = torch.tensor(np.log(0.2), requires_grad=True)
    alpha_opt = torch.optim.Adam([log_alpha], lr=1e-3)
    target_entropy, gamma, tau = -4.0, 0.99, 0.005
    size = 100_000
    buf_o, buf_a = np.zeros((size, obs_dim), np.float32), np.zeros((size, act_dim), np.float32)
    buf_r, buf_d, buf_n = np.zeros(size, np.float32), np.zeros(size, np.float32), np.zeros((size, obs_dim), np.float32)
    filled, head = 0, 0
    obs, _ = envs.reset(seed=args.seed)
    autoreset = np.zeros(args.num_envs, dtype=bool)
    returns, running = [], np.zeros(args.num_envs)
    started = time.perf_counter()
    for step in range(args.total_steps // args.num_envs):
        if filled < args.learning_starts:
            actions = rng.uniform(-1, 1, size=(args.num_envs, act_dim))
        else:
            with torch.no_grad():
                actions = actor.sample(torch.as_tensor(obs, dtype=torch.float32))[0].numpy().astype(np.float64)
        next_obs, rewards, terminated, truncated, _ = envs.step(actions)
        for i in range(args.num_envs):
            if autoreset[i]:
                continue  # the step into an autoreset: no transition
            buf_o[head], buf_a[head], buf_r[head] = obs[i], actions[i], rewards[i]
            buf_d[head], buf_n[head] = float(terminated[i]), next_obs[i]
            head, filled = (head + 1) % size, min(filled + 1, size)
            running[i] += rewards[i]
            if terminated[i] or truncated[i]:
                returns.append(running[i])
                running[i] = 0.0
        autoreset = terminated | truncated
        obs = next_obs
        if filled >= args.learning_starts:
            idx = rng.integers(0, filled, size=args.batch_size)
            o, a, r, d, n = (torch.as_tensor(x[idx]) for x in (buf_o, buf_a, buf_r, buf_d, buf_n))
            alpha = log_alpha.exp().detach()
            with torch.no_grad():
                na, nlog, _ = actor.sample(n)
                target = r + gamma * (1 - d) * (torch.min(q1_target(n, na), q2_target(n, na)) - alpha * nlog)
            q_loss = F.mse_loss(q1(o, a), target) + F.mse_loss(q2(o, a), target)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()
            pa, plog, _ = actor.sample(o)
            actor_loss = (alpha * plog - torch.min(q1(o, pa), q2(o, pa))).mean()
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            alpha_loss = -(log_alpha * (plog.detach() + target_entropy)).mean()
            alpha_opt.zero_grad()
            alpha_loss.backward()
            alpha_opt.step()
            with torch.no_grad():
                for net, tgt in ((q1, q1_target), (q2, q2_target)):
                    for w, t in zip(net.parameters(), tgt.parameters()):
                        t.mul_(1 - tau).add_(tau * w)
        if (step + 1) % 1000 == 0 and returns:
            print(f"vector step {step + 1}: mean return of the last 20 episodes {np.mean(returns[-20:]):.1f}")
    wall = time.perf_counter() - started

    def policy(observation):
        with torch.no_grad():
            return actor.sample(torch.as_tensor(observation, dtype=torch.float32)[None])[2][0].numpy()

    result = spacebot.evaluate(policy, episodes=100, seed=0, threads=1)
    print(
        f"{args.total_steps} environment steps in {wall:.0f} s; deterministic actor: "
        f"{result['successes']}/{result['episodes']} successes, {result['collisions']} collisions "
        f"(ceiling {result['oracle_feasible']})"
    )


if __name__ == "__main__":
    main()
