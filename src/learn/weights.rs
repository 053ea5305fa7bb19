//! One network and its optimizer's state in burnpack files (`<name>.bpk`,
//! `<name>_adam.bpk`): what every learner saves into a checkpoint folder
//! ([`super::checkpoint`] describes the folder).

use std::path::Path;

/// Writes `net` to `dir/<name>.bpk` and its optimizer's state to `dir/<name>_adam.bpk`;
/// an error names `what`.
pub fn save_trained<M: burn::module::Module + Clone>(
    net: &M,
    optim: &burn::optim::ModuleOptimizer,
    dir: &Path,
    name: &str,
    what: &str,
) -> Result<(), String> {
    net.clone()
        .save_file(dir.join(name))
        .map_err(|e| format!("cannot save the {what}: {e}"))?;
    optim
        .save(dir.join(format!("{name}_adam")))
        .map_err(|e| format!("cannot save the {what}'s optimizer: {e}"))
}

/// Loads what [`save_trained`] wrote into `net` and `optim` (of the shapes to expect); a
/// file of other shapes is an error naming `what`.
pub fn load_trained<M: burn::module::Module>(
    net: M,
    optim: burn::optim::ModuleOptimizer,
    dir: &Path,
    name: &str,
    what: &str,
) -> Result<(M, burn::optim::ModuleOptimizer), String> {
    let net = net
        .try_load_file(dir.join(format!("{name}.bpk")))
        .map_err(|e| format!("the checkpoint's {what} does not fit: {e}"))?;
    let optim = optim
        .load(dir.join(format!("{name}_adam.bpk")))
        .map_err(|e| format!("the checkpoint's {what}'s optimizer does not fit: {e}"))?;
    Ok((net, optim))
}

/// Loads only the weights `name.bpk` into `net` (for acting: no optimizer state).
pub fn load_weights<M: burn::module::Module>(
    net: M,
    dir: &Path,
    name: &str,
    what: &str,
) -> Result<M, String> {
    net.try_load_file(dir.join(format!("{name}.bpk")))
        .map_err(|e| format!("the checkpoint's {what} does not fit: {e}"))
}
