//! The tools around a pipeline: `record`, `replay` and `view` (each a service of the
//! pipeline it joins), with the JSON of a message both ways in `foxglove`; `map info`,
//! `dataset info`, `dataset folds` and `protocol`, which read a bundle, a dataset or the code's own layouts;
//! `cache info` and `cache prune`, the offline commands' descriptor cache.

pub mod cache;
pub mod dataset_folds;
pub mod dataset_info;
pub mod foxglove;
pub mod map_images;
pub mod map_info;
pub mod protocol;
pub mod raw_image;
pub mod record;
pub mod recording;
pub mod replay;
pub mod replay_bag;
pub mod view;
