//! Python bindings (placeholder replaced below).
