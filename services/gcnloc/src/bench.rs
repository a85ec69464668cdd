//! `gcnloc bench …`: the benchmarks of gcnloc-bench as commands (run by hand; see
//! docs/performance.md). The `gcnloc` crate's `bench` feature (on by default): a build without
//! it (scripts/demo.sh's) has no gcnloc-bench to compile, and says so when asked for one.

use crate::error::{done, Finished};
use clap::Subcommand;
use gcnloc_contract::fail::Failure;

#[derive(Subcommand, Debug)]
pub enum BenchCmd {
    /// One-way latency of 1080×800×3-byte frames through one hop and through a chain of three
    /// processes (p50/p99/max per hop), throughput, and a memcpy of the same frame.
    Ipc(gcnloc_bench::ipc::BenchArgs),
    /// Per-frame cost of the attribute filters (Canny, segmentation at each working size,
    /// depth) on 1080×800 frames in process, and frames/s between real processes with 1 and
    /// N instances of each service.
    Filters(gcnloc_bench::filters::BenchArgs),
    /// Descriptor time per image for each teacher, and ranking time per query against maps of
    /// 1k, 10k and 50k images.
    Teacher(gcnloc_bench::teacher::BenchArgs),
    /// The student's inference time per graph (MVIL 30 nodes and SVSL, one at a time and
    /// batched) and its training time for 31,835 graphs × 5 epochs on 1 and N threads.
    Gcn(gcnloc_bench::gcn::BenchArgs),
    /// Latency and throughput of gcnloc-bridge between two namespaces over loopback TCP, for
    /// 1080×800×3-byte frames and for rank vectors.
    Bridge(gcnloc_bench::bridge::BenchArgs),
    /// The live pipeline at a camera's size and rate under the launcher (map and student
    /// from the bundled data, the winter frames resized): lost, frames/s, latency capture →
    /// localization p50/p99, CPU cores, per service CPU and p50, with --record the recording.
    Live(gcnloc_bench::live::BenchArgs),
    /// The teacher at RobotCar scale on a synthetic map (default 50,000 images): ranking time
    /// per query, the teacher's memory, the bundle's load time, build-map's rate, SeqSLAM.
    Scale(gcnloc_bench::scale::BenchArgs),
    /// The live pipeline for --minutes on looped frames (default 30 at 1080×800, 30 Hz),
    /// stopped by SIGTERM: each process's VmRSS and open fds and the namespace's /dev/shm at
    /// the start, after the first minute and at the end, and per minute poses, top-1,
    /// latency p50/p99 and lost.
    Soak(gcnloc_bench::soak::BenchArgs),
}

/// The benchmark's name in messages, and how it finished.
pub fn dispatch(which: BenchCmd) -> (&'static str, Finished) {
    let bench = |r| done(r, Failure::failed);
    match which {
        BenchCmd::Ipc(args) => ("bench ipc", bench(gcnloc_bench::ipc::run(&args))),
        BenchCmd::Filters(args) => ("bench filters", bench(gcnloc_bench::filters::run(&args))),
        BenchCmd::Teacher(args) => ("bench teacher", bench(gcnloc_bench::teacher::run(&args))),
        BenchCmd::Gcn(args) => ("bench gcn", bench(gcnloc_bench::gcn::run(&args))),
        BenchCmd::Live(args) => ("bench live", bench(gcnloc_bench::live::run(&args))),
        BenchCmd::Bridge(args) => ("bench bridge", bench(gcnloc_bench::bridge::run(&args))),
        BenchCmd::Scale(args) => ("bench scale", bench(gcnloc_bench::scale::run(&args))),
        BenchCmd::Soak(args) => ("bench soak", bench(gcnloc_bench::soak::run(&args))),
    }
}

/// One process of `gcnloc bench ipc` (the hidden `bench-ipc-peer`).
pub fn peer(args: &gcnloc_bench::ipc::PeerArgs) -> (&'static str, Finished) {
    (
        "bench-ipc-peer",
        done(gcnloc_bench::ipc::peer(args), Failure::failed),
    )
}
