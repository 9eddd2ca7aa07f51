"""Pure math of the vehicle: attitude convention, frames, mixer, flatness map, inverse dynamics."""
