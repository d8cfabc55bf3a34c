//! Figures: styles, colour maps, plots and shaded meshes (to be written).
