//! SVG plot (stub).
