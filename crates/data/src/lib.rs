//! motdetr-data (being built).
