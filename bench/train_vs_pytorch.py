"""PyTorch reference for the trainer benchmark: the same 9-H-3 tanh network, the same
standardisation, full-batch L-BFGS (history 10, strong Wolfe line search), float64, on the same
samples and split fraction. Prints one JSON line with wall and CPU time (of
opt.step alone, all threads' CPU time summed) and final MSEs.

Used by bench/train_vs_pytorch.sh; not part of the product.
"""
import json
import sys
import time

import numpy as np
import torch


def main():
    path, hidden, iters, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    torch.set_num_threads(threads)
    torch.manual_seed(1)
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    rng = np.random.default_rng(1)
    idx = rng.permutation(len(d))
    n_val = int(round(0.15 * len(d)))
    val, tr = d[idx[:n_val]], d[idx[n_val:]]
    mu, sd = tr.mean(0), tr.std(0)
    sd[sd < 1e-12] = 1.0
    norm = lambda a: (a - mu) / sd  # noqa: E731
    xt = torch.tensor(norm(tr)[:, :9], dtype=torch.float64)
    yt = torch.tensor(norm(tr)[:, 9:], dtype=torch.float64)
    xv = torch.tensor(norm(val)[:, :9], dtype=torch.float64)
    yv = torch.tensor(norm(val)[:, 9:], dtype=torch.float64)
    net = torch.nn.Sequential(
        torch.nn.Linear(9, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, 3)
    ).double()
    opt = torch.optim.LBFGS(
        net.parameters(),
        lr=1.0,
        max_iter=iters,
        max_eval=iters * 5,
        history_size=10,
        tolerance_grad=1e-12,
        tolerance_change=0.0,
        line_search_fn="strong_wolfe",
    )
    loss_fn = torch.nn.MSELoss()

    def closure():
        opt.zero_grad()
        loss = loss_fn(net(xt), yt)
        loss.backward()
        return loss

    t0, c0 = time.perf_counter(), time.process_time()
    opt.step(closure)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    state = opt.state[opt._params[0]]
    with torch.no_grad():
        tr_mse = loss_fn(net(xt), yt).item()
        va_mse = loss_fn(net(xv), yv).item()
    print(json.dumps({
        "impl": f"pytorch-{torch.__version__}-threads{threads}",
        "wall_s": wall,
        "cpu_s": cpu,
        "iterations": int(state.get("n_iter", 0)),
        "train_mse": tr_mse,
        "validation_mse": va_mse,
    }))


if __name__ == "__main__":
    main()
