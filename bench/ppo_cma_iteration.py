#!/usr/bin/env python3
"""One PPO-CMA iteration in PyTorch on the CPU, the same work `agvuav bench learn` times:
policy mean and log-variance networks and a value network (tanh MLPs, 3 x 512 by default;
`--activation leaky-relu` for ppocma's leaky ReLU, slope 0.1),
N = 4,096 samples of 220 observations and 3 actions, minibatch 512, K = 100 Adam updates
per network (variance first with the mean held fixed, then the mean with the variance
held fixed and mirrored negative-advantage actions; each held-fixed network evaluated once
per fit on all N samples, as agvuav does on the distinct rows it draws), sigmoid soft
clips on the mean and the log-variance as in ppocma, inference on all N samples. Prints one JSON object with samples_per_s.

    python3 bench/ppo_cma_iteration.py [--hidden 512 512 512] [--samples 4096] [--activation tanh] [--compile]

`--compile`: PyTorch at its best, the networks' forward passes and losses under
`torch.compile` (inductor, C++ on the CPU) and each Adam step compiled too; one untimed
iteration first compiles everything (minutes), then the timed one runs the compiled code.

Needs torch from PyPI (`pip install torch`); bench/compare.sh runs both sides.
"""
import argparse
import json
import os
import time

import torch


def mlp(inputs, hidden, outputs, activation="tanh"):
    layers, width = [], inputs
    for h in hidden:
        nonlinearity = torch.nn.Tanh() if activation == "tanh" else torch.nn.LeakyReLU(0.1)
        layers += [torch.nn.Linear(width, h), nonlinearity]
        width = h
    layers.append(torch.nn.Linear(width, outputs))
    return torch.nn.Sequential(*layers)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--hidden", type=int, nargs="+", default=[512, 512, 512])
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--obs", type=int, default=220)
    parser.add_argument("--activation", choices=["tanh", "leaky-relu"], default="tanh")
    parser.add_argument("--compile", action="store_true", help="torch.compile; one untimed warm-up iteration")
    args = parser.parse_args()
    run = setup(args, compiled=args.compile)
    if args.compile:
        run()  # compiles every graph; not timed
    print(json.dumps(run()))


def setup(args, compiled):
    """The networks, optimisers and data; returns a function that runs one PPO-CMA
    iteration on them and returns its timings."""
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    n, d, k, minibatch, updates = args.samples, args.obs, 3, 512, 100
    act = args.activation
    mean, log_var, value = mlp(d, args.hidden, k, act), mlp(d, args.hidden, k, act), mlp(d, args.hidden, 1, act)
    adam = lambda net: torch.optim.Adam(net.parameters(), lr=5e-4)
    mean_opt, var_opt, value_opt = adam(mean), adam(log_var), adam(value)
    obs = torch.rand(n, d) * 2 - 1

    lo, hi = 2 * torch.log(torch.tensor(0.01)), 2 * torch.log(torch.tensor(2.0))
    soft_mean = lambda x: torch.sigmoid(mean(x)) * 2 - 1
    soft_var = lambda x: (lo + (hi - lo) * torch.sigmoid(log_var(x))).exp()
    log_density = lambda a, mu, c: -0.5 * (((a - mu) ** 2 / c + c.log()).sum(1, keepdim=True))

    def variance_loss(x, a, adv, mu):
        return -(adv.clamp_min(0) * log_density(a, mu, soft_var(x))).mean()

    def mean_loss(x, a, adv, old, c):
        mu = soft_mean(x)
        kernel = torch.exp(-0.5 * (a - old) ** 2 / c).mean(1, keepdim=True)
        return -(adv.clamp_min(0) * log_density(a, mu, c)).mean() - (
            (-adv).clamp_min(0) * kernel * log_density(2 * old - a, mu, c)
        ).mean()

    def value_loss(x, r):
        return ((value(x) - r) ** 2).mean()

    steps = {"mean": mean_opt.step, "var": var_opt.step, "value": value_opt.step}
    if compiled:
        variance_loss, mean_loss, value_loss = map(torch.compile, (variance_loss, mean_loss, value_loss))
        soft_mean, soft_var = torch.compile(soft_mean), torch.compile(soft_var)
        steps = {name: torch.compile(step) for name, step in steps.items()}

    def run():
        start = time.perf_counter()
        with torch.no_grad():
            old_mean, old_var = soft_mean(obs), soft_var(obs)
        inference_s = time.perf_counter() - start
        actions = (old_mean + torch.rand(n, k) * 2 - 1).clamp(-1, 1)
        advantages = torch.rand(n, 1) * 2 - 1
        returns = torch.rand(n, 1) * 2 - 1

        start = time.perf_counter()
        # The held-fixed network's outputs once per fit, on every sample (it does not move
        # during the fit), then indexed per minibatch: what agvuav does on the distinct rows.
        with torch.no_grad():
            held_mean = soft_mean(obs)
        for _ in range(updates):
            i = torch.randint(0, n, (minibatch,))
            x, a, adv = obs[i], actions[i], advantages[i]
            loss = variance_loss(x, a, adv, held_mean[i])
            var_opt.zero_grad()
            loss.backward()
            steps["var"]()
        variance_update_s = time.perf_counter() - start
        start_mean = time.perf_counter()
        with torch.no_grad():
            mu_old = soft_mean(obs)
            held_var = soft_var(obs)
        for _ in range(updates):
            i = torch.randint(0, n, (minibatch,))
            x, a, adv, old = obs[i], actions[i], advantages[i], mu_old[i]
            loss = mean_loss(x, a, adv, old, held_var[i])
            mean_opt.zero_grad()
            loss.backward()
            steps["mean"]()
        policy_update_s = time.perf_counter() - start
        mean_update_s = time.perf_counter() - start_mean

        start = time.perf_counter()
        for _ in range(updates):
            i = torch.randint(0, n, (minibatch,))
            loss = value_loss(obs[i], returns[i])
            value_opt.zero_grad()
            loss.backward()
            steps["value"]()
        value_update_s = time.perf_counter() - start

        total = inference_s + policy_update_s + value_update_s
        return {
            "framework": f"torch {torch.__version__}" + (" compiled" if compiled else ""),
            "threads": torch.get_num_threads(),
            "hidden": args.hidden,
            "samples": n,
            "minibatch": minibatch,
            "updates_per_network": updates,
            "policy_update_s": policy_update_s,
            "variance_update_s": variance_update_s,
            "mean_update_s": mean_update_s,
            "value_update_s": value_update_s,
            "inference_s": inference_s,
            "samples_per_s": n / total,
        }

    return run


if __name__ == "__main__":
    main()
