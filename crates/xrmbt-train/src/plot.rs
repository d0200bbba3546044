//! Charts a person can read: titled axes with units and tick values, and a legend naming
//! every series — the training curves and `xrmbt eval`'s box plot.

use crate::render::Image;

pub const BLACK: [u8; 3] = [0, 0, 0];
const GREY: [u8; 3] = [225, 225, 225];

/// A plotting area inside an image, mapping data to pixels (y optionally log10).
pub struct Axes {
    pub left: f32,
    pub top: f32,
    pub width: f32,
    pub height: f32,
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub log_y: bool,
}

/// A short number for a tick label.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a >= 10.0 || a == 0.0 {
        format!("{:.0}", v)
    } else if a >= 1.0 {
        format!("{:.1}", v)
    } else {
        format!("{:.3}", v)
    }
}

impl Axes {
    /// Axes filling `img` but for margins that leave room for the labels.
    pub fn in_image(img: &Image, x: (f64, f64), y: (f64, f64), log_y: bool) -> Self {
        let y = if log_y {
            (y.0.max(1e-12).log10(), y.1.max(1e-12).log10())
        } else {
            y
        };
        let pad = |(a, b): (f64, f64)| if b > a { (a, b) } else { (a - 0.5, a + 0.5) };
        Self {
            left: 72.0,
            top: 36.0,
            width: img.width as f32 - 92.0,
            height: img.height as f32 - 90.0,
            x: pad(x),
            y: pad(y),
            log_y,
        }
    }

    pub fn px(&self, x: f64, y: f64) -> (f32, f32) {
        let y = if self.log_y { y.max(1e-12).log10() } else { y };
        let fx = (x - self.x.0) / (self.x.1 - self.x.0);
        let fy = (y - self.y.0) / (self.y.1 - self.y.0);
        (
            self.left + fx as f32 * self.width,
            self.top + self.height - fy as f32 * self.height,
        )
    }

    /// The frame, grid lines and tick values on both axes (`x_ticks: false` leaves the x axis
    /// to the caller, for category labels), the title above and the axis titles.
    pub fn draw(&self, img: &mut Image, title: &str, x_title: &str, y_title: &str, x_ticks: bool) {
        let (l, t, w, h) = (self.left, self.top, self.width, self.height);
        for i in 0..=5 {
            let f = i as f64 / 5.0;
            let yv = self.y.0 + f * (self.y.1 - self.y.0);
            let y = t + h - f as f32 * h;
            img.line((l, y), (l + w, y), GREY);
            let shown = if self.log_y { 10f64.powf(yv) } else { yv };
            let label = tick_label(shown);
            img.text(
                l as i32 - 6 - 8 * label.len() as i32,
                y as i32 - 4,
                &label,
                1,
                BLACK,
            );
            if x_ticks {
                let xv = self.x.0 + f * (self.x.1 - self.x.0);
                let x = l + f as f32 * w;
                img.line((x, t + h), (x, t + h + 4.0), BLACK);
                let label = tick_label(xv);
                let half = 4 * label.len() as i32;
                img.text(x as i32 - half, (t + h) as i32 + 8, &label, 1, BLACK);
            }
        }
        img.line((l, t + h), (l + w, t + h), BLACK);
        img.line((l, t), (l, t + h), BLACK);
        let centre = |s: &str, width: f32| {
            ((width as i32 - 8 * s.chars().count() as i32) / 2).max(4 - l as i32)
        };
        img.text(l as i32 + centre(title, w), 10, title, 1, BLACK);
        img.text(
            l as i32 + centre(x_title, w),
            img.height as i32 - 20,
            x_title,
            1,
            BLACK,
        );
        let y_len = 8 * y_title.chars().count() as i32;
        img.text_vertical(8, t as i32 + (h as i32 - y_len) / 2, y_title, BLACK);
    }

    /// A legend box in the corner of the plotting area where it hides the least of what is
    /// drawn there already (the top-right on a tie); returns its top-left pixel.
    pub fn legend(&self, img: &mut Image, entries: &[(&str, [u8; 3])]) -> (i32, i32) {
        let longest = entries
            .iter()
            .map(|e| e.0.chars().count())
            .max()
            .unwrap_or(0);
        let (bw, bh) = (34 + 8 * longest as i32, 6 + 14 * entries.len() as i32);
        let (right, left) = (
            (self.left + self.width) as i32 - bw - 6,
            self.left as i32 + 6,
        );
        let (top, bottom) = (
            self.top as i32 + 6,
            (self.top + self.height) as i32 - bh - 6,
        );
        // Data pixels: neither the background, the grid nor the frame and labels.
        let hidden = |(x0, y0): (i32, i32)| {
            (y0.max(0)..(y0 + bh).min(img.height as i32))
                .flat_map(|y| (x0.max(0)..(x0 + bw).min(img.width as i32)).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let c = img.rgb[y as usize * img.width + x as usize];
                    c != [255, 255, 255] && c != GREY && c != BLACK
                })
                .count()
        };
        let corners = [(right, top), (left, top), (right, bottom), (left, bottom)];
        let (x0, y0) = corners
            .into_iter()
            .min_by_key(|&c| hidden(c))
            .expect("four corners");
        for y in y0..y0 + bh {
            for x in x0..x0 + bw {
                img.put(x, y, [255, 255, 255]);
            }
        }
        for (i, (name, color)) in entries.iter().enumerate() {
            let y = y0 + 7 + 14 * i as i32;
            for dy in -1..=1 {
                img.line(
                    ((x0 + 6) as f32, (y + dy) as f32),
                    ((x0 + 24) as f32, (y + dy) as f32),
                    *color,
                );
            }
            img.text(x0 + 30, y - 4, name, 1, BLACK);
        }
        (x0, y0)
    }
}

/// One named line of a chart.
pub struct Series {
    pub name: String,
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

/// A line chart of `series`, `width` × `height` pixels.
pub fn line_chart(
    width: usize,
    height: usize,
    titles: [&str; 3],
    log_y: bool,
    series: &[Series],
) -> Image {
    let mut img = Image::new(width, height, [255, 255, 255]);
    let span = |values: Vec<f64>| {
        values
            .into_iter()
            .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)))
    };
    // A missing value (NaN: the SPC + MPE log's training loss before the first step) or, on
    // a log scale, a non-positive one is left out, and so are the segments that end on it.
    let drawable = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0);
    let points: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(drawable)
        .collect();
    let x = span(points.iter().map(|p| p.0).collect());
    let mut y = span(points.iter().map(|p| p.1).collect());
    if x.0 > x.1 {
        img.text(20, 20, "no data yet", 1, BLACK);
        return img;
    }
    if !log_y {
        y.0 = y.0.min(0.0);
    }
    let axes = Axes::in_image(&img, x, y, log_y);
    axes.draw(&mut img, titles[0], titles[1], titles[2], true);
    for s in series {
        for w in s
            .points
            .windows(2)
            .filter(|w| drawable(&w[0]) && drawable(&w[1]))
        {
            img.line(axes.px(w[0].0, w[0].1), axes.px(w[1].0, w[1].1), s.color);
        }
    }
    let entries: Vec<(&str, [u8; 3])> = series.iter().map(|s| (s.name.as_str(), s.color)).collect();
    axes.legend(&mut img, &entries);
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chart draws its lines in the series' colours and its labels in black.
    #[test]
    fn a_chart_has_its_lines_and_its_text() {
        let series = [Series {
            name: "train".into(),
            color: [30, 90, 230],
            points: vec![(0.0, 3.0), (100.0, 1.0)],
        }];
        let img = line_chart(400, 300, ["title", "step", "cm"], false, &series);
        let count = |c: [u8; 3]| img.rgb.iter().filter(|p| **p == c).count();
        assert!(count([30, 90, 230]) > 100);
        assert!(count(BLACK) > 500);
        // A missing value draws no line to it: the chart is the one without it.
        let gap = [Series {
            name: "train".into(),
            color: [30, 90, 230],
            points: vec![(0.0, 3.0), (100.0, 1.0), (150.0, f64::NAN)],
        }];
        let with_gap = line_chart(400, 300, ["title", "step", "cm"], false, &gap);
        assert_eq!(with_gap.rgb, img.rgb);
    }

    /// The legend goes where it hides no curve: top-right over a falling loss curve, another
    /// corner over a curve that rises into the top right.
    #[test]
    fn the_legend_keeps_off_the_curves() {
        let entries = [("validation lower body", [200, 60, 40])];
        for (rising, top_right) in [(false, true), (true, false)] {
            let mut img = Image::new(600, 400, [255, 255, 255]);
            let axes = Axes::in_image(&img, (0.0, 100.0), (0.0, 10.0), false);
            let (a, b) = if rising { (0.0, 10.0) } else { (10.0, 0.0) };
            img.line(axes.px(0.0, a), axes.px(100.0, b), [200, 60, 40]);
            let before = img.rgb.clone();
            let (x0, y0) = axes.legend(&mut img, &entries);
            let right = (axes.left + axes.width) as i32 - x0 < x0 - axes.left as i32;
            let top = y0 - (axes.top as i32) < 20;
            assert_eq!(
                right && top,
                top_right,
                "rising {rising}: box at ({x0}, {y0})"
            );
            // Nothing of the curve is painted over.
            let covered = before
                .iter()
                .zip(&img.rgb)
                .filter(|(b, a)| **b == [200, 60, 40] && **a != [200, 60, 40])
                .count();
            assert_eq!(covered, 0, "rising {rising}");
        }
    }
}
