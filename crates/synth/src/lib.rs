//! motdetr-synth (being built).
