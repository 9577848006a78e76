pub mod roll;
pub mod datalink;
pub mod mems;
pub mod sensing;
