//! PNG plots of the accuracy bench: image PSNR against bytes (rate–distortion,
//! one curve per variant, the photo baselines dashed with triangles, a
//! codec's quality sweep one curve) and against encode time.

use super::{Accuracy, Row};
use plotters::prelude::*;

/// The whole picture; the chart takes all but the legend's column on the
/// right, so the legend never covers a curve or the axis's label (a bench
/// draws some thirty of them).
const SIZE: (u32, u32) = (1260, 640);
const LEGEND_WIDTH: u32 = 380;
const LEGEND_ROW: i32 = 18;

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
        let (area, legend) = root.split_horizontally(SIZE.0 - LEGEND_WIDTH);
        let mut chart = ChartBuilder::on(&area)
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
        // Per curve: its label, colour and whether it is a photo baseline.
        let mut entries: Vec<(String, RGBAColor, bool)> = Vec::new();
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
                    .map_err(e)?;
                entries.push((format!("{name} (photos + lumigraph)"), shade, true));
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
                .map_err(e)?;
            entries.push((name.clone(), colour, false));
            chart
                .draw_series(
                    series
                        .into_iter()
                        .map(|p| Circle::new(p, 4, colour.filled())),
                )
                .map_err(e)?;
        }
        draw_legend(&legend, &entries)?;
        root.present().map_err(e)?;
    }
    let rgba: Vec<u8> = buf
        .chunks(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    crate::png::write_png_rgba8(SIZE.0, SIZE.1, &rgba).map_err(|e| e.to_string())
}

/// The legend's row pitch for `n` curves in a column `height` pixels
/// tall: 18 px, closer where more curves than that would fit.
fn legend_row(height: i32, n: usize) -> i32 {
    LEGEND_ROW
        .min((height - LEGEND_ROW) / (n as i32 + 1))
        .max(8)
}

/// The legend in its own column: a line sample (dashed with a triangle for
/// a photo baseline, solid with a dot for a variant) and the curve's name,
/// one row each from the top.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, RGBAColor, bool)],
) -> Result<(), String> {
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    let row = legend_row(area.dim_in_pixel().1 as i32, entries.len());
    for (i, (name, colour, photos)) in entries.iter().enumerate() {
        let y = LEGEND_ROW + row * (i as i32 + 1);
        let (x0, x1) = (8, 36);
        if *photos {
            for x in (x0..x1).step_by(10) {
                area.draw(&PathElement::new(
                    vec![(x, y), ((x + 6).min(x1), y)],
                    colour.stroke_width(3),
                ))
                .map_err(e)?;
            }
            area.draw(&TriangleMarker::new((22, y), 5, colour.filled()))
                .map_err(e)?;
        } else {
            area.draw(&PathElement::new(
                vec![(x0, y), (x1, y)],
                colour.stroke_width(2),
            ))
            .map_err(e)?;
            area.draw(&Circle::new((22, y), 3, colour.filled()))
                .map_err(e)?;
        }
        area.draw(&Text::new(name.clone(), (x1 + 8, y - 7), font.clone()))
            .map_err(e)?;
    }
    Ok(())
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

    #[test]
    fn every_curve_gets_a_legend_row_inside_the_picture() {
        let h = SIZE.1 as i32;
        assert_eq!(legend_row(h, 28), LEGEND_ROW);
        for n in 1..=70 {
            let row = legend_row(h, n);
            let last = LEGEND_ROW + row * n as i32;
            assert!(last + 7 <= h, "{n} curves: the last row at {last} of {h}");
        }
    }
}
