//! Real data (stub).
