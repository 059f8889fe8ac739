//! The tokens one frame brings: `x_i = [g_i; l_{i,1}, ..., l_{i,N}]`.

/// The visual tokens of one front-view frame: one global token `g_i` and `N`
/// local tokens (appendix A.2). `T` is any payload: a tensor row, an id, an
/// index for tracing.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTokens<T> {
    /// The global token `g_i`.
    pub global: T,
    /// The local tokens `l_{i,1..N}`.
    pub locals: Vec<T>,
}

impl<T> FrameTokens<T> {
    /// A frame from its global token and local tokens.
    pub fn new(global: T, locals: Vec<T>) -> Self {
        Self { global, locals }
    }

    /// The `1 + N` tokens in order, global first.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        std::iter::once(&self.global).chain(self.locals.iter())
    }
}
