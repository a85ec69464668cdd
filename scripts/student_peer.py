"""The default student's peer in PyTorch, for docs/performance.md (issue 16, point 6): the
same learned alignment as gcnloc-gcn's default student (services/gcn/src/aligned/), timed
the way `gcnloc bench gcn` times it (its `student` part). Run by hand, not in CI:

    python3 -m venv /tmp/torchenv && /tmp/torchenv/bin/pip install torch numpy
    /tmp/torchenv/bin/python scripts/student_peer.py [--map-images 1788] [--json]

Model (the module doc of aligned.rs): a sequence is W = 10 frames x K = 2 attribute images
(rgb, canny), each node the teacher's top_k = 64 nearest map images, nearest first; every
alignment m of the map gets s(m) = sum over nodes (t, k), listed images j at position p and
offsets d (reach D = 0: one) of w[t,k,d] . phi(p) where m = j - t - d, phi(p) = (1/(p+1),
1/sqrt(p+1), 1 - p/top_k); the class logits are exp(ln a) times the best s(m) inside each class,
softmax cross-entropy, an L2 pull of the weights back to the aligned sum (lambda 1e-3), Adam
(lr 0.01), batches of 32. Written batched the way PyTorch wants it: one `scatter_add` of every
listed image's contribution into a (batch x N) score matrix, one `scatter_reduce` ("amax") of
it into (batch x C) class scores, autograd for the gradient.

The synthetic map and sequences are the bench's: N map images in C = 86 runs of classes; a
sequence starting at map image m lists m + t first three times in four for its frame t, then
other random images (drawn at once: an id may repeat in a list, which costs the same); training draws, for every start j < N - W, one of 4 versions of each
frame's node lists at random, 10 epochs.

Inference: median over 2,000 sequences after 50 warm-up, one per call and per sequence in calls
of 32, one thread, no autograd. Training: wall time on one thread (gcnloc's default student
trains on one) and on two.
"""

import argparse
import json
import statistics
import time

import torch

C, W, K, TOP_K, REACH = 86, 10, 2, 64, 0
NODES, OFFSETS = W * K, 2 * REACH + 1
EPOCHS, BATCH, LR, PULL = 10, 32, 0.01, 1e-3


def phi():
    p = torch.arange(TOP_K, dtype=torch.float32)
    return torch.stack([1 / (p + 1), 1 / torch.sqrt(p + 1), 1 - p / TOP_K], dim=1)


class Aligned(torch.nn.Module):
    def __init__(self, map_classes):
        super().__init__()
        w0 = torch.zeros(NODES, OFFSETS, 3)
        w0[0::K, REACH, 0] = 1.0  # the aligned sum: RGB nodes, offset 0, reciprocal rank
        self.register_buffer("w0", w0)
        self.w = torch.nn.Parameter(w0.clone())
        self.log_scale = torch.nn.Parameter(torch.zeros(()))
        self.register_buffer("phi", phi())
        self.register_buffer("classes", map_classes)
        t = torch.arange(NODES) // K
        o = torch.arange(OFFSETS) - REACH
        # m = j - t - o for node (t, k), offset o
        self.register_buffer("shift", (t[:, None, None] + o[None, :, None]).long())

    def forward(self, lists):
        """lists: (B, NODES, TOP_K) map image ids; returns (B, C) logits."""
        b, n = lists.shape[0], self.classes.shape[0]
        contrib = torch.einsum("nob,pb->nop", self.w, self.phi)  # (NODES, OFFSETS, TOP_K)
        m = lists[:, :, None, :] - self.shift[None]  # (B, NODES, OFFSETS, TOP_K)
        valid = (m >= 0) & (m < n)
        values = contrib[None].expand(b, -1, -1, -1) * valid
        s = torch.zeros(b, n).scatter_add(1, m.clamp(0, n - 1).reshape(b, -1), values.reshape(b, -1))
        best = torch.full((b, C), float("-inf")).scatter_reduce(
            1, self.classes.expand(b, n), s, reduce="amax", include_self=True
        )
        return self.log_scale.exp() * best


def node_lists(gen, near, n):
    """For each id of `near` (any shape), TOP_K map images: `near` first three times in four,
    then random ones (drawn at once, so an id may repeat in a list: the work is the same)."""
    lists = torch.randint(0, n, near.shape + (TOP_K,), generator=gen)
    first = torch.rand(near.shape, generator=gen) < 0.75
    lists[..., 0] = torch.where(first, near, lists[..., 0])
    return lists


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--map-images", type=int, default=1788)
    p.add_argument("--graphs", type=int, default=2000)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    n = args.map_images
    gen = torch.Generator().manual_seed(1)
    map_classes = (torch.arange(n) * C // n).long()
    model = Aligned(map_classes)

    starts = torch.randint(0, n - W, (args.graphs + 50,), generator=gen)
    queries = node_lists(gen, starts[:, None] + torch.arange(NODES)[None] // K, n)
    torch.set_num_threads(1)
    with torch.no_grad():
        times = []
        for i in range(args.graphs + 50):
            t = time.perf_counter()
            torch.softmax(model(queries[i : i + 1]), dim=1).topk(5, dim=1)
            if i >= 50:
                times.append((time.perf_counter() - t) * 1e6)
        one = statistics.median(times)
        batched = []
        for i in range(0, args.graphs - BATCH + 1, BATCH):
            t = time.perf_counter()
            torch.softmax(model(queries[i : i + BATCH]), dim=1).topk(5, dim=1)
            batched.append((time.perf_counter() - t) * 1e6 / BATCH)
        batch32 = statistics.median(batched)

    # [map image][version][slot][position]
    versions = node_lists(gen, torch.arange(n)[:, None, None].expand(n, 4, K), n)
    sequences = n - W
    labels_of = map_classes[:sequences]
    train = {}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        model = Aligned(map_classes)
        opt = torch.optim.Adam(model.parameters(), lr=LR)
        t = time.perf_counter()
        for _ in range(EPOCHS):
            order = torch.randperm(sequences, generator=gen)
            for s in range(0, sequences, BATCH):
                idx = order[s : s + BATCH]
                frames = idx[:, None] + torch.arange(W)[None]  # (B, W)
                v = torch.randint(0, 4, frames.shape, generator=gen)
                lists = versions[frames, v].reshape(len(idx), NODES, TOP_K)
                opt.zero_grad()
                loss = torch.nn.functional.cross_entropy(model(lists), labels_of[idx])
                loss = loss + PULL * ((model.w - model.w0) ** 2).sum()
                loss.backward()
                opt.step()
        train[threads] = time.perf_counter() - t

    report = {
        "torch": torch.__version__,
        "map_images": n,
        "us_per_sequence_one_at_a_time_1_thread": one,
        "us_per_sequence_batch32_1_thread": batch32,
        "train_s_1_thread": train[1],
        "train_s_2_threads": train[2],
        "train_sequences": sequences,
        "epochs": EPOCHS,
    }
    print(json.dumps(report, indent=2) if args.json else report)


if __name__ == "__main__":
    main()
