//! Writing figures (SVG, PNG), the error cases, and Markdown tables.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use plot::{
    markdown_table, write_png, write_png_sized, write_svg, CurvePoint, Figure, FigureProblem,
    PlotError, Series,
};

/// A fresh directory under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "plot-test-{tag}-{}-{nanos}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The names of the files in the directory, sorted.
    fn listing(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Three decaying learning curves with bands, like the paper's Fig. 3.
fn curve(name: &str, start: f64, rate: f64, floor: f64) -> Series {
    let points = (1..=15)
        .map(|i| {
            let x = f64::from(i * 20);
            let mean = floor + (start - floor) * (-rate * f64::from(i)).exp();
            CurvePoint::new(x, mean, 0.1 * mean)
        })
        .collect();
    Series::new(name, points)
}

fn three_series() -> Figure {
    Figure::new("Door opening: learning curves", "episodes", "final cost")
        .with_series(curve("PILQR", 30.0, 0.35, 2.0))
        .with_series(curve("LQR-FLM", 30.0, 0.45, 6.0))
        .with_series(curve("PI²", 30.0, 0.12, 3.0))
        .with_threshold(4.0, "success threshold")
}

fn problem(err: PlotError) -> FigureProblem {
    match err {
        PlotError::InvalidFigure { problem, .. } => problem,
        other => panic!("expected InvalidFigure, got {other:?}"),
    }
}

/// (width, height) from a PNG's IHDR chunk, after checking the signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 33, "PNG too short: {} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn svg_has_title_series_names_and_threshold_label() {
    let dir = TempDir::new("svg");
    let path = dir.path("curves.svg");
    write_svg(&three_series(), &path).unwrap();
    assert_eq!(dir.listing(), ["curves.svg"], "no .tmp left behind");
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    assert!(svg.contains(r#"width="1000" height="650""#));
    for text in [
        "Door opening: learning curves",
        "episodes",
        "final cost",
        "PILQR",
        "LQR-FLM",
        "PI²",
        "success threshold",
    ] {
        assert!(svg.contains(text), "SVG lacks {text:?}");
    }
    // One band per series (a filled polygon) plus the square, triangle and diamond markers.
    assert!(svg.matches("<polygon").count() >= 3);
    assert!(svg.matches("<polyline").count() >= 3, "one line per series");
}

#[test]
fn svg_escapes_markup_in_names() {
    let dir = TempDir::new("svg-escape");
    let path = dir.path("escape.svg");
    let fig = Figure::new("a < b & c", "x", "y").with_series(curve("PI² <fast>", 5.0, 0.2, 1.0));
    write_svg(&fig, &path).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.contains("a &lt; b &amp; c"));
    assert!(svg.contains("PI² &lt;fast&gt;"));
    assert!(!svg.contains("<fast>"));
}

#[test]
fn png_has_signature_size_and_every_series_colour() {
    let dir = TempDir::new("png");
    let path = dir.path("curves.png");
    write_png(&three_series(), &path).unwrap();
    assert_eq!(dir.listing(), ["curves.png"], "no .tmp left behind");
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(png_size(&bytes), (1000, 650));

    // Decode and look for the three series' line colours (blue, orange, green).
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let pixels = &pixels[..info.buffer_size()];
    let count = |rgb: [u8; 3]| pixels.chunks_exact(3).filter(|p| *p == rgb).count();
    for rgb in [[31, 119, 180], [255, 127, 14], [44, 160, 44]] {
        assert!(
            count(rgb) > 200,
            "colour {rgb:?} drawn on {} pixels",
            count(rgb)
        );
    }
    // Text is rasterised: dark pixels beyond the lines and the dashed threshold.
    assert!(count([0, 0, 0]) > 500, "black pixels {}", count([0, 0, 0]));
}

#[test]
fn png_of_requested_size_and_log_axis() {
    let dir = TempDir::new("png-sized");
    let path = dir.path("small.png");
    write_png_sized(&three_series().with_log_y(true), &path, 640, 400).unwrap();
    assert_eq!(png_size(&std::fs::read(&path).unwrap()), (640, 400));
    let svg = dir.path("log.svg");
    write_svg(&three_series().with_log_y(true), &svg).unwrap();
    assert!(std::fs::read_to_string(&svg).unwrap().contains("PI²"));
    assert_eq!(dir.listing(), ["log.svg", "small.png"]);
}

#[test]
fn rewriting_replaces_the_file() {
    let dir = TempDir::new("rewrite");
    let path = dir.path("fig.svg");
    write_svg(&three_series(), &path).unwrap();
    let other = Figure::new("second version", "x", "y").with_series(curve("only", 3.0, 0.1, 1.0));
    write_svg(&other, &path).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.contains("second version") && !svg.contains("LQR-FLM"));
    assert_eq!(dir.listing(), ["fig.svg"]);
}

#[test]
fn nan_points_are_skipped_and_nan_std_draws_no_band() {
    let dir = TempDir::new("nan");
    let mut s = curve("diverged later", 10.0, 0.3, 1.0);
    s.points[3].mean = f64::NAN;
    s.points[4].x = f64::INFINITY;
    s.points[5].std = f64::NAN;
    let fig = Figure::new("t", "x", "y").with_series(s);
    write_svg(&fig, &dir.path("a.svg")).unwrap();
    write_png(&fig, &dir.path("a.png")).unwrap();
    assert_eq!(dir.listing(), ["a.png", "a.svg"]);
}

#[test]
fn single_point_and_constant_series_draw() {
    let dir = TempDir::new("degenerate");
    let fig = Figure::new("t", "x", "y")
        .with_series(Series::from_triples("one", [(5.0, 2.0, 0.0)]))
        .with_series(Series::from_triples(
            "flat",
            [(5.0, 2.0, 0.0), (5.0, 2.0, 0.0)],
        ));
    write_png(&fig, &dir.path("a.png")).unwrap();
    write_svg(&fig.with_log_y(true), &dir.path("a.svg")).unwrap();
    // No title, no axis labels, an unlabelled threshold.
    let bare = Figure {
        series: vec![curve("bare", 3.0, 0.2, 1.0)],
        threshold: Some((2.0, String::new())),
        ..Figure::default()
    };
    write_png(&bare, &dir.path("bare.png")).unwrap();
    assert_eq!(dir.listing(), ["a.png", "a.svg", "bare.png"]);
}

#[test]
fn no_series_is_an_error_and_writes_nothing() {
    let dir = TempDir::new("empty");
    let fig = Figure::new("t", "x", "y");
    let path = dir.path("a.svg");
    let err = write_svg(&fig, &path).unwrap_err();
    assert_eq!(err.path(), path);
    assert!(
        err.to_string().contains(&path.display().to_string()),
        "{err}"
    );
    assert_eq!(problem(err), FigureProblem::NoSeries);
    assert_eq!(
        problem(write_png(&fig, &dir.path("a.png")).unwrap_err()),
        FigureProblem::NoSeries
    );
    assert!(dir.listing().is_empty(), "{:?}", dir.listing());
}

#[test]
fn series_without_points_is_an_error() {
    let dir = TempDir::new("no-points");
    let fig = three_series().with_series(Series::new("nothing", vec![]));
    let err = write_svg(&fig, &dir.path("a.svg")).unwrap_err();
    assert_eq!(
        problem(err),
        FigureProblem::EmptySeries {
            name: "nothing".into()
        }
    );
}

#[test]
fn all_nan_series_is_an_error_naming_it() {
    let dir = TempDir::new("all-nan");
    let nan = Series::from_triples(
        "broken",
        [
            (f64::NAN, 1.0, 0.1),
            (1.0, f64::NAN, 0.1),
            (2.0, f64::INFINITY, 0.0),
        ],
    );
    let fig = three_series().with_series(nan);
    let err = write_png(&fig, &dir.path("a.png")).unwrap_err();
    assert!(err.to_string().contains("\"broken\""), "{err}");
    assert_eq!(
        problem(err),
        FigureProblem::NoFinitePoints {
            name: "broken".into()
        }
    );
    assert!(dir.listing().is_empty());
}

#[test]
fn missing_directory_is_an_error_naming_the_path() {
    let dir = TempDir::new("missing");
    for name in ["a.svg", "a.png"] {
        let path = dir.path("no-such-dir").join(name);
        let result = if name.ends_with("svg") {
            write_svg(&three_series(), &path)
        } else {
            write_png(&three_series(), &path)
        };
        let err = result.unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }), "{err:?}");
        assert_eq!(err.path(), path);
        let msg = err.to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(std::error::Error::source(&err).is_some());
    }
    assert!(dir.listing().is_empty());
}

#[test]
fn target_that_is_a_directory_leaves_no_tmp() {
    let dir = TempDir::new("is-dir");
    let path = dir.path("taken");
    std::fs::create_dir(&path).unwrap();
    let err = write_svg(&three_series(), &path).unwrap_err();
    assert!(matches!(err, PlotError::Write { .. }), "{err:?}");
    assert_eq!(dir.listing(), ["taken"]);
}

#[test]
fn bad_numbers_are_errors() {
    let dir = TempDir::new("bad-numbers");
    let path = dir.path("a.png");
    let p = path.as_path();
    let negative = Series::from_triples("neg", [(0.0, 1.0, 0.1), (1.0, 1.0, -0.5)]);
    assert!(matches!(
        problem(write_png(&three_series().with_series(negative), p).unwrap_err()),
        FigureProblem::InvalidStd { ref series, x, std } if series == "neg" && x == 1.0 && std == -0.5
    ));
    let infinite = Series::from_triples("inf", [(0.0, 1.0, f64::INFINITY)]);
    assert!(matches!(
        problem(write_png(&three_series().with_series(infinite), p).unwrap_err()),
        FigureProblem::InvalidStd { .. }
    ));
    let zero = Series::from_triples("zero", [(0.0, 1.0, 0.1), (1.0, 0.0, 0.0)]);
    assert_eq!(
        problem(write_png(&three_series().with_series(zero).with_log_y(true), p).unwrap_err()),
        FigureProblem::NonPositiveOnLogAxis {
            series: "zero".into(),
            x: 1.0,
            mean: 0.0
        }
    );
    assert!(matches!(
        problem(write_png(&three_series().with_threshold(f64::NAN, "t"), p).unwrap_err()),
        FigureProblem::InvalidThreshold { log_y: false, .. }
    ));
    assert!(matches!(
        problem(
            write_png(
                &three_series().with_log_y(true).with_threshold(-1.0, "t"),
                p
            )
            .unwrap_err()
        ),
        FigureProblem::InvalidThreshold { log_y: true, .. }
    ));
    let huge = Series::from_triples("huge", [(0.0, 1e308, 0.0), (1.0, -1e308, 0.0)]);
    assert!(matches!(
        problem(write_png(&Figure::new("t", "x", "y").with_series(huge), p).unwrap_err()),
        FigureProblem::AxisRange { axis: "y", .. }
    ));
    assert_eq!(
        problem(write_png_sized(&three_series(), p, 0, 650).unwrap_err()),
        FigureProblem::ImageSize {
            width: 0,
            height: 650
        }
    );
    assert!(dir.listing().is_empty());
}

#[test]
fn curve_point_from_samples() {
    let p = CurvePoint::from_samples(3.0, &[1.0, 2.0, 3.0]);
    assert_eq!((p.x, p.mean), (3.0, 2.0));
    assert!((p.std - (2.0f64 / 3.0).sqrt()).abs() < 1e-15);
    assert_eq!(
        CurvePoint::from_samples(1.0, &[f64::NAN, 4.0]),
        CurvePoint::new(1.0, 4.0, 0.0)
    );
    assert!(CurvePoint::from_samples(1.0, &[]).mean.is_nan());
}

#[test]
fn markdown_table_is_padded_github_markdown() {
    let rows = vec![
        vec!["PILQR".to_string(), "2.17".to_string(), "yes".to_string()],
        vec!["PI²".to_string(), "3.47".to_string(), "no".to_string()],
    ];
    let expected = "\
| algorithm | final cost | success |
| --------- | ---------- | ------- |
| PILQR     | 2.17       | yes     |
| PI²       | 3.47       | no      |
";
    assert_eq!(
        markdown_table(&["algorithm", "final cost", "success"], &rows),
        expected
    );
}

#[test]
fn markdown_table_ragged_rows_and_escapes() {
    let rows = vec![
        vec!["x|y".to_string()],
        vec!["1".to_string(), "2\nline".to_string(), "3".to_string()],
    ];
    let expected = "\
| a    | b      |     |
| ---- | ------ | --- |
| x\\|y |        |     |
| 1    | 2 line | 3   |
";
    assert_eq!(markdown_table(&["a", "b"], &rows), expected);
    assert_eq!(markdown_table(&[], &[]), "");
}
