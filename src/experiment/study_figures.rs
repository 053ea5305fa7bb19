//! The paper's figures from a study's runs (one PNG each, Fig. 1–3 and 5–9): which runs
//! and series each panel draws, smoothed as TensorBoard does; the drawing primitives are
//! [`super::figures`].

use super::figures::{Curve, Dots, Panel, across_runs, model_color, smooth, write_png};
use super::report::{Episodes, RunResult, demo_sizes};
use super::{GymCurve, StudyOptions, read_json};
use crate::learn::config::Model;
use plotters::style::RGBColor;
use std::path::Path;

/// Curves are smoothed like TensorBoard's slider, at this weight (≈ 20 episodes).
pub const SMOOTHING: f64 = 0.95;
/// Size of a one-panel and a two-panel figure, pixels.
pub const ONE_PANEL: (u32, u32) = (900, 560);
pub const TWO_PANELS: (u32, u32) = (1500, 560);
pub const THREE_PANELS: (u32, u32) = (1800, 560);

/// The figures a study writes, with their size.
pub fn figure_files() -> Vec<(&'static str, (u32, u32))> {
    vec![
        ("fig1-toy.png", THREE_PANELS),
        ("fig2-gym-reward.png", ONE_PANEL),
        ("fig3-gym-std.png", ONE_PANEL),
        ("fig5-reward.png", ONE_PANEL),
        ("fig6-steps-gail-bc.png", TWO_PANELS),
        ("fig7-data-size.png", TWO_PANELS),
        ("fig8-collisions.png", ONE_PANEL),
        ("fig9-iadrl-vs-proposed.png", TWO_PANELS),
    ]
}

/// The smoothed mean ± std over the runs of `model` (main runs), of one series.
fn model_curve(
    results: &[RunResult],
    pick: impl Fn(&RunResult) -> bool,
    series: Series,
    label: &str,
    color: RGBColor,
    share: f64,
) -> Option<Curve> {
    let runs: Vec<Vec<f64>> = results
        .iter()
        .filter(|r| pick(r))
        .map(|r| smooth(series(&r.episodes), SMOOTHING))
        .collect();
    if runs.is_empty() {
        return None;
    }
    let (mut mean, mut lo, mut hi) = across_runs(&runs);
    let keep = ((mean.len() as f64 * share).ceil() as usize).min(mean.len());
    mean.truncate(keep);
    lo.truncate(keep);
    hi.truncate(keep);
    Some(Curve {
        label: label.into(),
        color,
        x: (1..=mean.len()).map(|i| i as f64).collect(),
        y: mean,
        band: Some((lo, hi)),
    })
}

/// Which series of a run's episodes a curve shows.
type Series = fn(&Episodes) -> &Vec<f64>;

fn returns(e: &Episodes) -> &Vec<f64> {
    &e.returns
}

fn steps(e: &Episodes) -> &Vec<f64> {
    &e.steps
}

fn collisions_of(e: &Episodes) -> &Vec<f64> {
    &e.collisions
}

fn completion_of(e: &Episodes) -> &Vec<f64> {
    &e.completion
}

pub(super) fn main_run(model: Model) -> impl Fn(&RunResult) -> bool {
    move |r| r.spec.model == model && r.spec.demo_steps.is_none()
}

fn curves_of(results: &[RunResult], models: &[Model], series: Series, share: f64) -> Vec<Curve> {
    models
        .iter()
        .filter_map(|&m| {
            model_curve(
                results,
                main_run(m),
                series,
                display_name(m),
                model_color(m.name()),
                share,
            )
        })
        .collect()
}

/// The paper's names for the models.
fn display_name(model: Model) -> &'static str {
    match model {
        Model::Ppo => "PPO",
        Model::PpoCma => "PPO-CMA",
        Model::Bc => "BC",
        Model::Gail => "GAIL",
        Model::Iadrl => "IADRL",
        Model::PpoCmaGail => "proposed (PPO-CMA + GAIL)",
    }
}

fn panel(title: &str, y_label: &str, curves: Vec<Curve>) -> Panel {
    Panel {
        title: title.into(),
        x_label: "training episode".into(),
        y_label: y_label.into(),
        curves,
        ..Panel::default()
    }
}

pub(super) fn draw_figures(options: &StudyOptions, results: &[RunResult]) -> Result<(), String> {
    let out = &options.out;
    let fig = |file: &str, size: (u32, u32), panels: &[Panel]| {
        write_png(&out.join(file), size.0, size.1, panels)
    };
    let five = [
        Model::Ppo,
        Model::Bc,
        Model::Gail,
        Model::Iadrl,
        Model::PpoCmaGail,
        Model::PpoCma,
    ];
    fig(
        "fig5-reward.png",
        ONE_PANEL,
        &[panel(
            "Accumulated reward per episode",
            "episode return",
            curves_of(results, &five, returns, 1.0),
        )],
    )?;
    fig(
        "fig6-steps-gail-bc.png",
        TWO_PANELS,
        &[
            panel(
                "(a) GAIL",
                "steps per episode",
                curves_of(results, &[Model::Gail], steps, 1.0),
            ),
            panel(
                "(b) BC",
                "steps per episode",
                curves_of(results, &[Model::Bc], steps, 1.0),
            ),
        ],
    )?;
    fig("fig7-data-size.png", TWO_PANELS, &fig7_panels(results))?;
    let mut collisions = panel(
        "Collisions per episode",
        "collisions (log scale)",
        curves_of(results, &five, collisions_of, 1.0),
    );
    collisions.log_y = true;
    fig("fig8-collisions.png", ONE_PANEL, &[collisions])?;
    let pair = [Model::Iadrl, Model::PpoCmaGail];
    let mut completion = panel(
        "(a) Task completion rate",
        "completion",
        curves_of(results, &pair, completion_of, 1.0),
    );
    completion.y_range = Some((0.0, 1.05));
    fig(
        "fig9-iadrl-vs-proposed.png",
        TWO_PANELS,
        &[
            completion,
            panel(
                "(b) Steps per episode",
                "steps",
                curves_of(results, &pair, steps, 1.0),
            ),
        ],
    )?;
    draw_toy(out)?;
    draw_gym(out, options)
}

/// Fig. 7: (a) the proposed model by demo size, (b) the small-data period.
fn fig7_panels(results: &[RunResult]) -> [Panel; 2] {
    let sizes = demo_sizes(results);
    let palette = [
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(214, 39, 40),
    ];
    // Smallest green, largest red, orange between (as the paper colours its periods).
    let color = |i: usize, n: usize| {
        if n <= 1 {
            palette[2]
        } else {
            palette[((2 * i) as f64 / (n - 1) as f64).round() as usize]
        }
    };
    let n = sizes.len() + 1;
    let mut by_size: Vec<Curve> = sizes
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let size = *s;
            model_curve(
                results,
                move |r| r.spec.model == Model::PpoCmaGail && r.spec.demo_steps == Some(size),
                returns,
                &format!("{size} demo steps"),
                color(i, n),
                1.0,
            )
        })
        .collect();
    by_size.extend(model_curve(
        results,
        main_run(Model::PpoCmaGail),
        returns,
        "the whole demo",
        color(n - 1, n),
        1.0,
    ));
    let small = curves_of(
        results,
        &[Model::PpoCmaGail, Model::Iadrl, Model::Ppo],
        returns,
        1.0 / 3.0,
    );
    [
        panel("(a) Reward by demo size", "episode return", by_size),
        panel(
            "(b) Small data: the first third of training",
            "episode return",
            small,
        ),
    ]
}

/// Fig. 1: the toy's three methods.
fn draw_toy(out: &Path) -> Result<(), String> {
    use crate::learn::toy::{ToyConfig, ToyMethod, run_toy};
    let config = ToyConfig::default();
    let panels: Vec<Panel> = [
        (ToyMethod::PpoCma, "PPO-CMA"),
        (ToyMethod::Ppo, "PPO"),
        (ToyMethod::PolicyGradient, "policy gradient (unclipped)"),
    ]
    .into_iter()
    .map(|(method, title)| {
        let (history, _) = run_toy(method, &config, 0);
        let shown = history.iter().step_by(4);
        let mut positive = Vec::new();
        let mut negative = Vec::new();
        for it in shown {
            for (a, adv) in it.actions.iter().zip(&it.advantages) {
                let p = (f64::from(a[0]), f64::from(a[1]));
                if *adv > 0.0 {
                    positive.push(p)
                } else {
                    negative.push(p)
                }
            }
        }
        let path = Curve {
            label: "mean".into(),
            color: RGBColor(20, 20, 20),
            x: history.iter().map(|h| f64::from(h.mean[0])).collect(),
            y: history.iter().map(|h| f64::from(h.mean[1])).collect(),
            band: None,
        };
        Panel {
            title: title.into(),
            x_label: "a1".into(),
            y_label: "a2".into(),
            curves: vec![path],
            dots: vec![
                Dots {
                    label: "advantage > 0".into(),
                    color: RGBColor(40, 180, 70),
                    points: positive,
                },
                Dots {
                    label: "advantage ≤ 0".into(),
                    color: RGBColor(220, 50, 50),
                    points: negative,
                },
            ],
            ..Panel::default()
        }
    })
    .collect();
    write_png(
        &out.join("fig1-toy.png"),
        THREE_PANELS.0,
        THREE_PANELS.1,
        &panels,
    )
}

/// Figs. 2–3: PPO-CMA vs PPO on Pendulum, from the cached gym runs.
fn draw_gym(out: &Path, options: &StudyOptions) -> Result<(), String> {
    let mut reward = Vec::new();
    let mut std = Vec::new();
    for (algo, label) in [("ppo-cma", "PPO-CMA"), ("ppo", "PPO")] {
        let curves: Vec<GymCurve> = (0..options.seeds)
            .map(|s| out.join("gym").join(format!("{algo}-s{s}.json")))
            .filter(|p| p.exists())
            .map(|p| read_json(&p))
            .collect::<Result<_, _>>()?;
        if curves.is_empty() {
            continue;
        }
        let iterations = |c: &[f64]| (1..=c.len()).map(|i| i as f64).collect::<Vec<_>>();
        for (into, pick) in [
            (
                &mut reward,
                (|c: &GymCurve| c.mean_return.clone()) as fn(&GymCurve) -> Vec<f64>,
            ),
            (&mut std, |c: &GymCurve| c.std.clone()),
        ] {
            let runs: Vec<Vec<f64>> = curves.iter().map(pick).collect();
            let (mean, lo, hi) = across_runs(&runs);
            into.push(Curve {
                label: label.into(),
                color: model_color(algo),
                x: iterations(&mean),
                y: mean,
                band: Some((lo, hi)),
            });
        }
    }
    let iteration_panel = |title: &str, y: &str, curves| Panel {
        title: title.into(),
        x_label: "iteration".into(),
        y_label: y.into(),
        curves,
        ..Panel::default()
    };
    write_png(
        &out.join("fig2-gym-reward.png"),
        ONE_PANEL.0,
        ONE_PANEL.1,
        &[iteration_panel(
            "Pendulum: mean episode return",
            "return",
            reward,
        )],
    )?;
    write_png(
        &out.join("fig3-gym-std.png"),
        ONE_PANEL.0,
        ONE_PANEL.1,
        &[iteration_panel(
            "Pendulum: exploration std",
            "policy std",
            std,
        )],
    )
}
