#!/usr/bin/env python3
"""PyTorch reference of one Stream-AC step, timed single-threaded, for the side-by-side with
`cargo bench -p learner-proc`.

A port of the paper's code path (docs/algorithms/stream-ac.md): SEED's ActorMeanLN / CriticLN (3 × 256,
LayerNorm before tanh, state-independent log-std), SDRL's sparse init and AdaptiveObGD (or ObGD), and
SEED's `sample_action` + `update_params` — the same network and update the Rust learner runs. One step =
sample an action for s, then update on (s, a, r, s', done), with numpy inputs converted as SEED does.

    python3 bench/pytorch_stream_ac.py                 # adaptive-obgd+ln, human-readable
    python3 bench/pytorch_stream_ac.py --json          # one JSON line (read by the cargo bench)
    python3 bench/pytorch_stream_ac.py --method obgd   # plain networks + ObGD
"""

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn as nn
from torch.distributions import Normal


def sparse_init(tensor, sparsity):
    """SDRL sparse_init.py: U(±1/√fan_in), then ceil(sparsity·fan_in) zeros per output row."""
    fan_out, fan_in = tensor.shape
    num_zeros = int(math.ceil(sparsity * fan_in))
    with torch.no_grad():
        tensor.uniform_(-math.sqrt(1.0 / fan_in), math.sqrt(1.0 / fan_in))
        for row in range(fan_out):
            tensor[row, torch.randperm(fan_in)[:num_zeros]] = 0
    return tensor


def initialize_weights(m):
    if isinstance(m, nn.Linear):
        sparse_init(m.weight, sparsity=0.9)
        m.bias.data.fill_(0.0)


class Mlp(nn.Module):
    """fc1 → [ln1] → tanh → fc2 → [ln2] → tanh → fc3 → [ln3] → tanh → head (SEED model.py)."""

    def __init__(self, n_in, n_out, hidden, ln, head):
        super().__init__()
        self.fc1, self.fc2, self.fc3 = nn.Linear(n_in, hidden), nn.Linear(hidden, hidden), nn.Linear(hidden, hidden)
        setattr(self, head, nn.Linear(hidden, n_out))
        self.head = head
        self.ln = ln
        if ln:
            self.ln1, self.ln2, self.ln3 = nn.LayerNorm(hidden), nn.LayerNorm(hidden), nn.LayerNorm(hidden)
        self.apply(initialize_weights)

    def forward(self, x):
        if self.ln:
            x = torch.tanh(self.ln1(self.fc1(x)))
            x = torch.tanh(self.ln2(self.fc2(x)))
            x = torch.tanh(self.ln3(self.fc3(x)))
        else:
            x = torch.tanh(self.fc1(x))
            x = torch.tanh(self.fc2(x))
            x = torch.tanh(self.fc3(x))
        return getattr(self, self.head)(x)


class ObGD(torch.optim.Optimizer):
    """SDRL optim.py ObGD."""

    def __init__(self, params, lr=1.0, gamma=0.99, lamda=0.8, kappa=2.0):
        super().__init__(params, dict(lr=lr, gamma=gamma, lamda=lamda, kappa=kappa))

    def step(self, delta, reset=False):
        z_sum = 0.0
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                if len(state) == 0:
                    state["eligibility_trace"] = torch.zeros_like(p.data)
                e = state["eligibility_trace"]
                e.mul_(group["gamma"] * group["lamda"]).add_(p.grad, alpha=1.0)
                z_sum += e.abs().sum().item()
        delta_bar = max(abs(delta), 1.0)
        dot_product = delta_bar * z_sum * group["lr"] * group["kappa"]
        step_size = group["lr"] / dot_product if dot_product > 1 else group["lr"]
        for group in self.param_groups:
            for p in group["params"]:
                e = self.state[p]["eligibility_trace"]
                p.data.add_(delta * e, alpha=-step_size)
                if reset:
                    e.zero_()


class AdaptiveObGD(torch.optim.Optimizer):
    """SDRL optim.py AdaptiveObGD (second moment of δ·e, bias-corrected, ε inside the sqrt)."""

    def __init__(self, params, lr=1.0, gamma=0.99, lamda=0.8, kappa=2.0, beta2=0.999, eps=1e-8):
        super().__init__(params, dict(lr=lr, gamma=gamma, lamda=lamda, kappa=kappa, beta2=beta2, eps=eps))
        self.counter = 0

    def step(self, delta, reset=False):
        z_sum = 0.0
        self.counter += 1
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                if len(state) == 0:
                    state["eligibility_trace"] = torch.zeros_like(p.data)
                    state["v"] = torch.zeros_like(p.data)
                e, v = state["eligibility_trace"], state["v"]
                e.mul_(group["gamma"] * group["lamda"]).add_(p.grad, alpha=1.0)
                v.mul_(group["beta2"]).addcmul_(delta * e, delta * e, value=1.0 - group["beta2"])
                v_hat = v / (1.0 - group["beta2"] ** self.counter)
                z_sum += (e / (v_hat + group["eps"]).sqrt()).abs().sum().item()
        delta_bar = max(abs(delta), 1.0)
        dot_product = delta_bar * z_sum * group["lr"] * group["kappa"]
        step_size = group["lr"] / dot_product if dot_product > 1 else group["lr"]
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                e, v = state["eligibility_trace"], state["v"]
                v_hat = v / (1.0 - group["beta2"] ** self.counter)
                p.data.addcdiv_(delta * e, (v_hat + group["eps"]).sqrt(), value=-step_size)
                if reset:
                    e.zero_()


class StreamAC:
    """SEED stream_ac_training_adapt_quad.py: sample_action and update_params."""

    def __init__(self, n_obs, n_act, method, hidden=256):
        ln = method == "adaptive-obgd+ln"
        opt = ObGD if method == "obgd" else AdaptiveObGD
        self.actor_mean = Mlp(n_obs, n_act, hidden, ln, "fc4")
        self.actor_logstd = nn.Parameter(torch.ones(1, n_act) * -0.5)
        self.critic = Mlp(n_obs, 1, hidden, ln, "value")
        self.gamma, self.entropy_coeff = 0.99, 0.01
        self.optimizer_policy = opt(list(self.actor_mean.parameters()) + [self.actor_logstd], lr=1.0, kappa=3.0)
        self.optimizer_value = opt(self.critic.parameters(), lr=1.0, kappa=2.0)

    def pi(self, x):
        return self.actor_mean(x), torch.exp(self.actor_logstd)

    def sample_action(self, s):
        x = torch.from_numpy(s).float().unsqueeze(0)
        mu, std = self.pi(x)
        return Normal(mu, std).sample().numpy()

    def update_params(self, s, a, r, s_prime, done):
        done_mask = 0 if done else 1
        s = torch.tensor(np.array(s), dtype=torch.float)
        a = torch.tensor(np.array(a), dtype=torch.float)
        r = torch.tensor(np.array(r), dtype=torch.float)
        s_prime = torch.tensor(np.array(s_prime), dtype=torch.float)
        done_mask = torch.tensor(np.array(done_mask), dtype=torch.float)

        v_s, v_prime = self.critic(s), self.critic(s_prime)
        td_target = r + self.gamma * v_prime * done_mask
        delta = td_target - v_s

        mu, std = self.pi(s)
        dist = Normal(mu, std)
        log_prob_pi = -(dist.log_prob(a)).sum()
        value_output = -v_s
        entropy_pi = -self.entropy_coeff * dist.entropy().sum() * torch.sign(delta).item()
        self.optimizer_value.zero_grad()
        self.optimizer_policy.zero_grad()
        value_output.backward()
        (log_prob_pi + entropy_pi).backward()
        self.optimizer_policy.step(delta.item(), reset=done)
        self.optimizer_value.step(delta.item(), reset=done)
        return delta.item()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default="adaptive-obgd+ln", choices=["obgd", "adaptive-obgd", "adaptive-obgd+ln"])
    ap.add_argument("--obs", type=int, default=35)
    ap.add_argument("--act", type=int, default=12)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--steps", type=int, default=100, help="steps per round")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    agent = StreamAC(args.obs, args.act, args.method)
    obs = rng.standard_normal((1024, args.obs)).astype(np.float32)
    t = 0

    def step():
        nonlocal t
        s, s2 = obs[t % 1024], obs[(t + 1) % 1024]
        a = agent.sample_action(s)
        done = (t + 1) % 200 == 0
        agent.update_params(s, a, 0.1 * float(s[0]), s2, done)
        t += 1

    for _ in range(100):  # warm-up
        step()
    per_step = []
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        for _ in range(args.steps):
            step()
        per_step.append((time.perf_counter() - t0) / args.steps * 1e6)
    med = statistics.median(per_step)
    out = {
        "method": args.method,
        "obs": args.obs,
        "act": args.act,
        "us_per_step_median": med,
        "us_per_step_min": min(per_step),
        "rounds": args.rounds,
        "steps_per_round": args.steps,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"PyTorch {torch.__version__} ({torch.get_num_threads()} thread): {args.method}, obs {args.obs} / act "
              f"{args.act}: {med:.0f} µs/step (median of {args.rounds} × {args.steps}; min {min(per_step):.0f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
