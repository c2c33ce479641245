//! Tradeoff (stub).

/// Arguments of `hairbench tradeoff`.
#[derive(clap::Args, Clone, Debug)]
pub struct TradeoffArgs {
    pub scene: std::path::PathBuf,
}

pub fn run(_args: &TradeoffArgs) -> Result<(), String> {
    Err("not yet".into())
}
