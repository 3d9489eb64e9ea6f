//! Draws a three-algorithm learning-curve figure (SVG and PNG, linear and log y) into a directory:
//! `cargo run -p plot --example curves -- /tmp/curves`.
use plot::{write_png, write_svg, CurvePoint, Figure, Series};
use std::path::PathBuf;

fn curve(name: &str, start: f64, rate: f64, floor: f64) -> Series {
    let points = (1..=20)
        .map(|i| {
            let x = f64::from(i * 20);
            let mean = floor + (start - floor) * (-rate * f64::from(i)).exp();
            CurvePoint::new(x, mean, 0.15 * mean)
        })
        .collect();
    Series::new(name, points)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/plot-example".into()),
    );
    std::fs::create_dir_all(&dir)?;
    let fig = Figure::new("Reacher: final distance to target", "episodes", "cost")
        .with_series(curve("PILQR", 30.0, 0.35, 2.0))
        .with_series(curve("LQR-FLM", 30.0, 0.45, 6.0))
        .with_series(curve("PI²", 30.0, 0.12, 3.0))
        .with_threshold(4.0, "success threshold");
    write_svg(&fig, &dir.join("curves.svg"))?;
    write_png(&fig, &dir.join("curves.png"))?;
    let log = fig.with_log_y(true);
    write_svg(&log, &dir.join("curves-log.svg"))?;
    write_png(&log, &dir.join("curves-log.png"))?;
    println!("wrote {}", dir.display());
    Ok(())
}
