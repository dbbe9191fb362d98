//! Scenes shipped in the binary. Their texts are the files of `experiments/scenes/`, included at
//! compile time, so the built-in scene and the file are always the same.

/// The built-in scenes: (name, text).
const SCENES: [(&str, &str); 2] = [
    (
        "oscillator",
        include_str!("../../experiments/scenes/oscillator.toml"),
    ),
    ("chain", include_str!("../../experiments/scenes/chain.toml")),
];

/// The text of the built-in scene `name`, if there is one.
///
/// - `oscillator`: 2D, one particle of 1 kg at (1, 0) on a spring of 1 N/m and rest length 0 to the
///   origin; `symplectic-euler`, dt = 0.1 s, t_end = 10 s.
/// - `chain`: 3D, 10 particles of 1 g hanging 0.1 m apart below a fixed one, springs of 1e4 N/m at
///   their initial length, gravity (0, 0, -9.81); `implicit-euler`, dt = 1/60 s, t_end = 2 s.
pub fn builtin(name: &str) -> Option<&'static str> {
    SCENES.iter().find(|(n, _)| *n == name).map(|(_, text)| *text)
}

/// The names of the built-in scenes.
pub fn builtin_names() -> impl Iterator<Item = &'static str> {
    SCENES.iter().map(|(n, _)| *n)
}
