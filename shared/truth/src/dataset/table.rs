//! A table of positions by frame number, `frame,latitude,longitude` per line (a header line
//! is allowed): the ground truth of a camera or video, whose frames have no files
//! (`gcnloc-source --camera … --truth positions.csv`). Frame n of the camera is the row whose
//! `frame` is n; its travelled distance is summed along the table's rows in frame order.

use super::folder::parse_poses;
use super::{odometry_from_positions, DatasetError, FrameReader, FrameRecord, Skipped};
use crate::dataset::{ImageError, PendingImage};
use std::path::{Path, PathBuf};

pub struct FrameTable {
    csv: PathBuf,
    frames: Vec<FrameRecord>,
}

impl FrameTable {
    pub fn open(csv: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(csv).map_err(DatasetError::read(csv))?;
        let mut rows = Vec::new();
        for (name, position) in parse_poses(csv, &text)? {
            let frame = name.parse::<u64>().map_err(|_| DatasetError::Invalid {
                path: csv.to_path_buf(),
                reason: format!("frame {name:?} is not a frame number (0, 1, …)"),
            })?;
            rows.push((frame, position));
        }
        if rows.is_empty() {
            return Err(DatasetError::Invalid {
                path: csv.to_path_buf(),
                reason: "no rows (frame,latitude,longitude)".into(),
            });
        }
        rows.sort_by_key(|(frame, _)| *frame);
        let mut frames: Vec<FrameRecord> = rows
            .into_iter()
            .enumerate()
            .map(|(i, (frame, position))| FrameRecord {
                route_index: frame,
                position: Some(position),
                ..FrameRecord::at(i, csv.to_path_buf())
            })
            .collect();
        odometry_from_positions(&mut frames);
        Ok(Self {
            csv: csv.to_path_buf(),
            frames,
        })
    }
}

impl FrameReader for FrameTable {
    fn describe(&self) -> String {
        self.csv.display().to_string()
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &[]
    }
    fn image(&self, record: &FrameRecord) -> Result<PendingImage, ImageError> {
        Err(ImageError {
            path: record.path.clone(),
            reason: "a table of positions has no images".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::temp_dir;
    use super::*;

    #[test]
    fn rows_are_keyed_by_frame_number_in_order_with_odometry() {
        let d = temp_dir("table");
        let csv = d.join("t.csv");
        std::fs::write(
            &csv,
            "frame,latitude,longitude\n5,51.751,-1.26\n2,51.75,-1.26\n",
        )
        .unwrap();
        let t = FrameTable::open(&csv).unwrap();
        let f = t.frames();
        assert_eq!((f[0].route_index, f[1].route_index), (2, 5));
        assert_eq!((f[0].index, f[1].index), (0, 1));
        assert!(
            (f[1].odometry_m - 111.26).abs() < 0.01,
            "{}",
            f[1].odometry_m
        );
        std::fs::write(&csv, "frame,latitude,longitude\nfirst,51.75,-1.26\n").unwrap();
        let e = FrameTable::open(&csv).err().unwrap().to_string();
        assert!(e.contains("t.csv") && e.contains("\"first\""), "{e}");
    }
}
