"""The student's peer in PyTorch, for docs/performance.md (issue 16, point 6): the same GCN as
gcnloc-gcn's paper student, timed the way `gcnloc bench gcn` times it. Run by hand, not in CI:

    python3 -m venv /tmp/torchenv && /tmp/torchenv/bin/pip install torch numpy
    /tmp/torchenv/bin/python scripts/gcn_peer.py [--json]

Model (services/gcn/src/model.rs): two graph convolutions Z = W (A H) + b with ReLU, C = 86 →
256 → 256, A the graph's adjacency with self-loops (a sum, not normalised), the mean over the
nodes, then a linear layer 256 → 86; softmax cross-entropy, Adam (lr 0.01), batches of 32.
Graphs: MVIL, W = 10 frames × K = 3 attributes = 30 nodes with gcnloc's 29 edges, as a
dense batched adjacency (`torch.bmm`). Features: 1/(rank + 1) of a random permutation per node, labels
random (the cost does not depend on the values).

Inference: median over 2,000 graphs after 50 warm-up graphs, one graph per call and per graph
in calls of 32, one thread, no autograd. Training: 31,835 graphs x 5 epochs, batch 32, on
two threads (torch.set_num_threads(2)), wall time.
"""

import argparse
import json
import statistics
import time

import torch

C, HIDDEN, W, K = 86, 256, 10, 3
NODES = W * K


def mvil_adjacency():
    """shared::graph::mvil_edges: the W RGB nodes in a chain, each frame's other K - 1
    attribute nodes joined to its RGB node (29 edges), plus self-loops."""
    a = torch.eye(NODES)
    edges = [(t - 1, t) for t in range(1, W)]
    edges += [(t, W + t * (K - 1) + k) for t in range(W) for k in range(K - 1)]
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    return a


class Student(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = torch.nn.Linear(C, HIDDEN)
        self.conv2 = torch.nn.Linear(HIDDEN, HIDDEN)
        self.out = torch.nn.Linear(HIDDEN, C)

    def forward(self, a, x):
        h = torch.relu(self.conv1(torch.bmm(a, x)))
        h = torch.relu(self.conv2(torch.bmm(a, h)))
        return self.out(h.mean(dim=1))


def features(n, gen):
    ranks = torch.argsort(torch.rand(n * NODES, C, generator=gen), dim=1).float()
    return (1.0 / (ranks + 1.0)).reshape(n, NODES, C)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--graphs", type=int, default=2000)
    p.add_argument("--train-graphs", type=int, default=31_835)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    gen = torch.Generator().manual_seed(1)
    model = Student()
    adjacency = mvil_adjacency()

    torch.set_num_threads(1)
    x = features(args.graphs + 50, gen)
    times = []
    with torch.no_grad():
        for i in range(args.graphs + 50):
            t = time.perf_counter()
            model(adjacency[None], x[i : i + 1])
            if i >= 50:
                times.append((time.perf_counter() - t) * 1e6)
        one = statistics.median(times)
        batched = []
        for i in range(0, args.graphs, 32):
            xb = x[i : i + 32]
            t = time.perf_counter()
            model(adjacency.expand(len(xb), NODES, NODES), xb)
            batched.append((time.perf_counter() - t) * 1e6 / len(xb))
        batch32 = statistics.median(batched)

    torch.set_num_threads(2)
    xt = features(args.train_graphs, gen)
    labels = torch.randint(0, C, (args.train_graphs,), generator=gen)
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    loss_fn = torch.nn.CrossEntropyLoss()
    t = time.perf_counter()
    for _ in range(args.epochs):
        order = torch.randperm(args.train_graphs, generator=gen)
        for s in range(0, args.train_graphs, 32):
            idx = order[s : s + 32]
            opt.zero_grad()
            loss = loss_fn(model(adjacency.expand(len(idx), NODES, NODES), xt[idx]), labels[idx])
            loss.backward()
            opt.step()
    train_s = time.perf_counter() - t

    report = {
        "torch": torch.__version__,
        "mvil30_us_per_graph_one_at_a_time_1_thread": one,
        "mvil30_us_per_graph_batch32_1_thread": batch32,
        "train_s_2_threads": train_s,
        "train_graphs": args.train_graphs,
        "epochs": args.epochs,
    }
    print(json.dumps(report, indent=2) if args.json else report)


if __name__ == "__main__":
    main()
