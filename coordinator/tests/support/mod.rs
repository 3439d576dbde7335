//! Shared by the integration tests (each file of `tests/` is its own crate).

/// The configuration of a small PointMaze run: a tiny policy, occupancy descriptor and
/// archive, with `batch` offspring per generation (and in the initial batch).
pub fn small_point_maze(seed: u64, generations: u32, episode_length: u32, batch: usize) -> String {
    format!(
        r#"
seed = {seed}
generations = {generations}
[env]
name = "point_maze"
episode_length = {episode_length}
[policy]
hidden = [8, 8]
[descriptor]
kind = "occupancy_l1"
occupancy_centroids = 16
occupancy_cvt_samples = 500
[archive]
cells = 24
cvt_samples = 500
[cvt]
max_iter = 30
[emitter]
batch_size = {batch}
initial_batch = {batch}
"#
    )
}
