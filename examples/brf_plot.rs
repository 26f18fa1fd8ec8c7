//! The BRF curves of docs/canopy.md: `cargo run --release --example brf_plot -- JSON SVG` draws,
//! from the JSON `tools/canopy_approximation.sh` writes, each canopy's BRF in the sun's principal
//! plane — the path tracer's (points with ±2 standard errors) and the approximation's (lines) —
//! against the signed view zenith, the red canopies in one panel and the bright one in another.

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use serde_json::Value;

/// One curve: its label and (signed zenith, value, standard error) per direction.
struct Curve {
    label: String,
    traced: Vec<(f64, f64, f64)>,
    approximated: Vec<(f64, f64)>,
}

/// The principal-plane zenith: + on the sun's side (azimuth 0), − on the forward side.
fn signed_zenith(d: &Value) -> f64 {
    let z = d["zenith_deg"].as_f64().unwrap_or(0.0);
    let az = d["azimuth_deg"].as_f64().unwrap_or(0.0);
    if !(90.0..=270.0).contains(&az) {
        z
    } else {
        -z
    }
}

fn curves(json: &Value) -> Result<Vec<Curve>> {
    let plots = json["plots"].as_array().context("no `plots`")?;
    let green = |v: &Value| v[1].as_f64().unwrap_or(f64::NAN);
    plots
        .iter()
        .filter(|p| p.get("brf_traced").is_some())
        .map(|p| {
            let traced = p["brf_traced"]["brf"]
                .as_array()
                .context("no traced BRF")?
                .iter()
                .map(|d| {
                    (
                        signed_zenith(d),
                        green(&d["value"]),
                        green(&d["standard_error"]),
                    )
                })
                .collect();
            let approximated = p["brf_approximation"]["approximation"]["brf"]
                .as_array()
                .context("no approximated BRF")?
                .iter()
                .map(|d| (signed_zenith(d), green(&d["value"])))
                .collect();
            Ok(Curve {
                label: format!("LAI {} {}", p["lai"], p["optics"].as_str().unwrap_or("?")),
                traced,
                approximated,
            })
        })
        .collect()
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    curves: &[&Curve],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: &dyn std::fmt::Display| anyhow!("cannot draw {title}: {e}");
    let y_max = curves
        .iter()
        .flat_map(|c| c.traced.iter().map(|t| t.1 + 2.0 * t.2))
        .fold(1e-6, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-80.0..80.0, 0.0..y_max)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("view zenith (°; + toward the sun, hot spot at +30°)")
        .y_desc("BRF (green band)")
        .draw()
        .map_err(|e| err(&e))?;
    let colours = [RED, BLUE, GREEN, MAGENTA];
    for (c, colour) in curves.iter().zip(colours) {
        let style = colour.stroke_width(2);
        chart
            .draw_series(LineSeries::new(c.approximated.iter().copied(), style))
            .map_err(|e| err(&e))?
            .label(format!("{}: approximation", c.label))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        chart
            .draw_series(c.traced.iter().map(|&(x, y, se)| {
                PathElement::new(
                    vec![(x, y - 2.0 * se), (x, y + 2.0 * se)],
                    colour.stroke_width(1),
                )
            }))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(
                c.traced
                    .iter()
                    .map(|&(x, y, _)| Circle::new((x, y), 4, colour.stroke_width(1))),
            )
            .map_err(|e| err(&e))?
            .label(format!("{}: path tracer (± 2 s.e.)", c.label))
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, colour.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, json, svg] = args.as_slice() else {
        anyhow::bail!("usage: brf_plot JSON SVG");
    };
    let text = std::fs::read_to_string(json).with_context(|| format!("reading {json}"))?;
    let value: Value = serde_json::from_str(&text).with_context(|| format!("parsing {json}"))?;
    let all = curves(&value).with_context(|| json.clone())?;
    let (red, bright): (Vec<&Curve>, Vec<&Curve>) =
        all.iter().partition(|c| c.label.contains("red"));
    let root = SVGBackend::new(svg, (1200, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{svg}: {e}"))?;
    let halves = root.split_evenly((1, 2));
    panel(
        &halves[0],
        "Red-band canopies (ρ 0.05, τ 0.015, soil 0.127)",
        &red,
    )?;
    panel(
        &halves[1],
        "Bright canopy (ρ 0.4, τ 0.3, soil 0.3)",
        &bright,
    )?;
    root.present().map_err(|e| anyhow!("{svg}: {e}"))?;
    println!("wrote {svg}");
    Ok(())
}
