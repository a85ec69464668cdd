//! `gcnloc cache info` and `gcnloc cache prune`: the descriptor cache of build-map, train and
//! eval ([`gcnloc_offline::cache`]) looked at and trimmed by hand.

use gcnloc_offline::cache::{self, show_size, CacheInfo, DEFAULT_MAX_SIZE};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct CacheDir {
    /// The cache folder (default: $XDG_CACHE_HOME/gcnloc/descriptors, else
    /// ~/.cache/gcnloc/descriptors, as build-map, train and eval use).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args, Debug)]
pub struct PruneArgs {
    #[command(flatten)]
    pub dir: CacheDir,
    /// Remove the least recently used entries until at most this much is left (bytes, or
    /// 500M, 2G, …; default 2G, the cap build-map, train and eval keep to).
    #[arg(long, value_parser = cache::parse_size, default_value_t = DEFAULT_MAX_SIZE)]
    pub max_size: u64,
}

impl CacheDir {
    /// The folder, which must exist (a cache never made is named, not created here).
    fn folder(&self) -> Result<PathBuf, String> {
        let dir = match &self.cache {
            Some(d) => d.clone(),
            None => cache::default_dir().ok_or("no $XDG_CACHE_HOME or $HOME: give --cache")?,
        };
        if !dir.is_dir() {
            return Err(format!("{}: no cache folder there", dir.display()));
        }
        Ok(dir)
    }
}

/// The table of `gcnloc cache info`.
pub fn render(i: &CacheInfo) -> String {
    let mut out = format!(
        "{}: {} entries, {}\n",
        i.dir.display(),
        i.entries,
        show_size(i.bytes)
    );
    for (group, n, bytes) in &i.groups {
        out += &format!("  {group:<24} {n:>9} entries {:>10}\n", show_size(*bytes));
    }
    out
}

pub fn info(a: &CacheDir) -> Result<(), String> {
    let i = cache::info(&a.folder()?)?;
    match a.json {
        true => super::print_json(&i),
        false => print!("{}", render(&i)),
    }
    Ok(())
}

pub fn prune(a: &PruneArgs) -> Result<(), String> {
    let dir = a.dir.folder()?;
    let p = cache::prune(&dir, a.max_size)?;
    match a.dir.json {
        true => super::print_json(&p),
        false => println!(
            "{}: removed {} entries ({}); {} entries ({}) left",
            dir.display(),
            p.removed,
            show_size(p.removed_bytes),
            p.left,
            show_size(p.left_bytes)
        ),
    }
    Ok(())
}
