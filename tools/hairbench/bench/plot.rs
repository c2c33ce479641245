//! A small SVG scatter plot of time against error with the Pareto front marked.
//!
//! Input: labelled points `(seconds, error)`. Output: SVG text — logarithmic time
//! axis, linear error axis from 0, every point labelled, the Pareto front (points no
//! other point beats in both time and error) joined by a line and drawn filled.
//! Written by hand: a few dozen lines of markup need no plotting library.

/// One point of the plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub label: String,
    pub seconds: f64,
    pub error: f64,
}

/// Indices of the Pareto-optimal points (lower time and lower error are better),
/// in order of increasing time.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> =
        (0..points.len()).filter(|&i| points[i].0.is_finite() && points[i].1.is_finite()).collect();
    order.sort_by(|&a, &b| points[a].0.total_cmp(&points[b].0).then(points[a].1.total_cmp(&points[b].1)));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The plot as SVG text.
pub fn svg(title: &str, y_label: &str, points: &[Point]) -> String {
    let (w, h) = (900.0, 600.0);
    let (left, right, top, bottom) = (80.0, 30.0, 50.0, 60.0);
    let finite: Vec<&Point> =
        points.iter().filter(|p| p.seconds > 0.0 && p.seconds.is_finite() && p.error.is_finite()).collect();
    let (mut t0, mut t1) =
        finite.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.seconds), b.max(p.seconds)));
    if !(t0 < t1) {
        t0 = t0.min(1.0) * 0.5;
        t1 = t0 * 4.0;
    }
    let (lt0, lt1) = ((t0 * 0.9).log10(), (t1 * 1.1).log10());
    let e1 = finite.iter().map(|p| p.error).fold(0.0f64, f64::max).max(1e-12) * 1.08;
    let x = |t: f64| left + (t.log10() - lt0) / (lt1 - lt0) * (w - left - right);
    let y = |e: f64| h - bottom - e / e1 * (h - top - bottom);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{}\" y=\"28\" font-size=\"16\" text-anchor=\"middle\">{}</text>\n",
        w / 2.0,
        escape(title)
    );
    // Axes, ticks and grid.
    s += &format!(
        "<line x1=\"{left}\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" stroke=\"black\"/>\n<line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{0}\" stroke=\"black\"/>\n",
        h - bottom,
        w - right
    );
    let mut decade = lt0.floor() as i32;
    while f64::from(decade) <= lt1 {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(decade);
            if t.log10() < lt0 || t.log10() > lt1 {
                continue;
            }
            let px = x(t);
            s += &format!(
                "<line x1=\"{px:.1}\" y1=\"{top}\" x2=\"{px:.1}\" y2=\"{}\" stroke=\"#ddd\"/>\n<text x=\"{px:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
                h - bottom,
                h - bottom + 16.0,
                format_seconds(t)
            );
        }
        decade += 1;
    }
    for k in 0..=5 {
        let e = e1 * f64::from(k) / 5.0;
        let py = y(e);
        s += &format!(
            "<line x1=\"{left}\" y1=\"{py:.1}\" x2=\"{}\" y2=\"{py:.1}\" stroke=\"#eee\"/>\n<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            w - right,
            left - 6.0,
            py + 4.0,
            format_error(e)
        );
    }
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">render time (s, median)</text>\n<text x=\"18\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">{}</text>\n",
        (left + w - right) / 2.0,
        h - 18.0,
        h / 2.0,
        h / 2.0,
        escape(y_label)
    );
    let coords: Vec<(f64, f64)> = finite.iter().map(|p| (p.seconds, p.error)).collect();
    let front = pareto_front(&coords);
    if front.len() > 1 {
        let path: Vec<String> = front.iter().map(|&i| format!("{:.1},{:.1}", x(coords[i].0), y(coords[i].1))).collect();
        s += &format!("<polyline points=\"{}\" fill=\"none\" stroke=\"#c33\" stroke-width=\"1.5\"/>\n", path.join(" "));
    }
    for (i, p) in finite.iter().enumerate() {
        let on_front = front.contains(&i);
        let (px, py) = (x(p.seconds), y(p.error));
        // Labels near the right edge go to the left of their point.
        let (lx, anchor) = if px > w - right - 160.0 { (px - 6.0, "end") } else { (px + 6.0, "start") };
        s += &format!(
            "<circle cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"4\" fill=\"{}\" stroke=\"#333\"/>\n<text x=\"{lx:.1}\" y=\"{:.1}\" fill=\"#333\" text-anchor=\"{anchor}\">{}</text>\n",
            if on_front { "#c33" } else { "white" },
            py - 4.0,
            escape(&p.label)
        );
    }
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#c33\">filled, joined: Pareto front</text>\n</svg>\n",
        w - right,
        top - 8.0
    );
    s
}

fn format_seconds(t: f64) -> String {
    if t >= 1.0 { format!("{t:.0}") } else { format!("{t:.2}") }
}

fn format_error(e: f64) -> String {
    if e == 0.0 {
        "0".into()
    } else if e >= 0.01 {
        format!("{e:.3}")
    } else {
        format!("{e:.1e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_only_undominated_points() {
        let p = [(1.0, 0.5), (2.0, 0.3), (1.5, 0.6), (3.0, 0.3), (4.0, 0.1), (0.5, 0.9)];
        assert_eq!(pareto_front(&p), vec![5, 0, 1, 4]);
        let svg = svg(
            "t",
            "e",
            &p.iter().map(|&(s, e)| Point { label: format!("<{s}>"), seconds: s, error: e }).collect::<Vec<_>>(),
        );
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<circle").count(), 6);
        assert!(svg.contains("&lt;4&gt;"));
    }
}
