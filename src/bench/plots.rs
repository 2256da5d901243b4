//! PNG plots of the accuracy bench: image PSNR against bytes (rate–distortion,
//! one curve per variant, the photo baselines dashed with triangles, a
//! codec's quality sweep one curve) and against encode time.

use super::{Accuracy, Row};
use plotters::prelude::*;

const SIZE: (u32, u32) = (900, 600);

fn e<E: std::fmt::Display>(err: E) -> String {
    err.to_string()
}

fn register_font() {
    // DejaVu Sans is compiled in: plots render the same on any machine.
    let _ =
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
}

/// The curve a row belongs to: its variant, for a photo codec's rows
/// (`ulr-avif-q50`) the codec's quality sweep (`ulr-avif`), and for the
/// first n photos (`ulr-avif-q50-first25`, `ulr-avif-q50-spread25`) the
/// stream of them in its order (`ulr-avif-q50-first-n`, `…-spread-n`).
fn curve(r: &Row) -> String {
    let v = &r.variant;
    if !v.starts_with("ulr-") {
        return v.clone();
    }
    for order in ["-first", "-spread"] {
        if let Some((stream, n)) = v.rsplit_once(order)
            && n.parse::<u32>().is_ok()
        {
            return format!("{stream}{order}-n");
        }
    }
    match v.rsplit_once("-q") {
        Some((codec, q)) if q.parse::<u32>().is_ok() => codec.to_string(),
        _ => v.clone(),
    }
}

/// Image PSNR against `x` (log axis), a curve per variant.
fn plot(
    acc: &Accuracy,
    title: &str,
    x_desc: &str,
    x: impl Fn(&Row) -> f64,
    x_fmt: &dyn Fn(&f64) -> String,
) -> Result<Vec<u8>, String> {
    register_font();
    let pts: Vec<&Row> = acc
        .rows
        .iter()
        .filter(|r| r.image_psnr_db.is_finite() && x(r) > 0.0)
        .collect();
    if pts.is_empty() {
        return Err("nothing to plot".into());
    }
    let (xmin, xmax) = pts.iter().fold((f64::INFINITY, 0f64), |(a, b), r| {
        (a.min(x(r)), b.max(x(r)))
    });
    let (ymin, ymax) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.image_psnr_db), b.max(r.image_psnr_db))
        });
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(
                (xmin * 0.8..xmax * 1.25).log_scale(),
                (ymin - 0.5)..(ymax + 0.5),
            )
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_labels(6)
            .x_label_formatter(x_fmt)
            .x_desc(x_desc)
            .y_desc("image PSNR of the test views (dB)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        let mut names: Vec<String> = Vec::new();
        for r in &pts {
            if !names.contains(&curve(r)) {
                names.push(curve(r));
            }
        }
        for (i, name) in names.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            let mut series: Vec<(f64, f64)> = pts
                .iter()
                .filter(|r| curve(r) == *name)
                .map(|r| (x(r), r.image_psnr_db))
                .collect();
            series.sort_by(|a, b| a.0.total_cmp(&b.0));
            // The photo baselines (the lumigraphs) in black, dashed, with
            // triangles: the anchor every variant's curve is judged against.
            if name.starts_with("ulr") {
                let shade = if *name == "ulr" {
                    BLACK.to_rgba()
                } else {
                    Palette99::pick(i).mix(0.9)
                };
                chart
                    .draw_series(DashedLineSeries::new(
                        series.clone(),
                        8,
                        5,
                        shade.stroke_width(3),
                    ))
                    .map_err(e)?
                    .label(format!("{name} (photos + lumigraph)"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], shade.stroke_width(3))
                    });
                chart
                    .draw_series(
                        series
                            .into_iter()
                            .map(|p| TriangleMarker::new(p, 7, shade.filled())),
                    )
                    .map_err(e)?;
                continue;
            }
            chart
                .draw_series(LineSeries::new(series.clone(), colour.stroke_width(2)))
                .map_err(e)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(
                    series
                        .into_iter()
                        .map(|p| Circle::new(p, 4, colour.filled())),
                )
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
    }
    let rgba: Vec<u8> = buf
        .chunks(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    crate::png::write_png_rgba8(SIZE.0, SIZE.1, &rgba).map_err(|e| e.to_string())
}

/// Rate–distortion: image PSNR against bytes.
pub fn rate_distortion(acc: &Accuracy) -> Result<Vec<u8>, String> {
    plot(
        acc,
        "Image PSNR against bytes",
        "MB fetched (the archive to term K; the photos' files and the mesh)",
        |r| if r.archive_bytes > 0 { r.archive_bytes } else { r.bytes } as f64,
        &|v| format!("{:.2}", v / 1e6),
    )
}

/// Image PSNR against encode time.
pub fn encode_time(acc: &Accuracy) -> Result<Vec<u8>, String> {
    plot(
        acc,
        "Image PSNR against encode time",
        "encode seconds (shared sampling included)",
        |r| r.encode_seconds,
        &|v| format!("{v:.1}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_codecs_qualities_share_one_curve_and_variants_keep_theirs() {
        let row = |v: &str| Row {
            variant: v.into(),
            ..Default::default()
        };
        assert_eq!(curve(&row("ulr-avif-q50")), "ulr-avif");
        assert_eq!(curve(&row("ulr-jpeg-q95")), "ulr-jpeg");
        assert_eq!(curve(&row("ulr")), "ulr");
        assert_eq!(curve(&row("edge-uniform")), "edge-uniform");
        // A variant whose name merely contains "-q" is not a sweep.
        assert_eq!(curve(&row("edge-quant")), "edge-quant");
        assert_eq!(curve(&row("edge-uniform-q2")), "edge-uniform-q2");
        assert_eq!(curve(&row("ulr-avif-q50-first25")), "ulr-avif-q50-first-n");
        assert_eq!(curve(&row("ulr-avif-q50-first100")), "ulr-avif-q50-first-n");
        assert_eq!(
            curve(&row("ulr-avif-q50-spread12")),
            "ulr-avif-q50-spread-n"
        );
        assert_eq!(curve(&row("texel-lumigraph")), "texel-lumigraph");
    }
}
