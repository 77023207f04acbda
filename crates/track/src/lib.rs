//! motdetr-track (being built).
