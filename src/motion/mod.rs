//! (Stage under construction: see the project's issues.)
