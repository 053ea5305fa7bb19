//! Rerun glue: recording streams (a `.rrd` file or a live viewer) and what the toy logs.
//! Series names are fixed so runs compare: `toy/<method>/{actions,mean,mean_norm,std}`
//! on the `iteration` timeline.

use crate::learn::toy::{ToyIteration, mean_norm};
use rerun::{Color, Points2D, RecordingStream, RecordingStreamBuilder, Scalars};
use std::path::Path;

/// A recording that writes `path`.
pub fn to_file(app: &'static str, path: &Path) -> Result<RecordingStream, String> {
    RecordingStreamBuilder::new(app)
        .save(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Logs one Fig. 1 panel: per iteration, the sampled actions coloured by the sign of
/// their advantage (green positive, red negative), the policy mean, ‖μ‖ and σ.
pub fn log_toy_panel(
    rec: &RecordingStream,
    method: &str,
    history: &[ToyIteration],
) -> Result<(), String> {
    let err = |e: rerun::RecordingStreamError| e.to_string();
    rec.log_static(
        format!("toy/{method}/optimum"),
        &Points2D::new([[0.0f32, 0.0]]).with_radii([0.03]),
    )
    .map_err(err)?;
    let (positive, negative) = (Color::from_rgb(40, 200, 70), Color::from_rgb(220, 50, 50));
    for (i, it) in history.iter().enumerate() {
        rec.set_time_sequence("iteration", i as i64);
        let colors: Vec<Color> = it
            .advantages
            .iter()
            .map(|a| if *a > 0.0 { positive } else { negative })
            .collect();
        rec.log(
            format!("toy/{method}/actions"),
            &Points2D::new(it.actions.clone())
                .with_colors(colors)
                .with_radii([0.01]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/mean"),
            &Points2D::new([it.mean])
                .with_radii([0.04])
                .with_colors([Color::WHITE]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/mean_norm"),
            &Scalars::new([f64::from(mean_norm(it))]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/std"),
            &Scalars::new([f64::from(it.std[0])]),
        )
        .map_err(err)?;
    }
    Ok(())
}
