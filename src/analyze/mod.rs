pub mod datalink;
pub mod mems;
pub mod roll;
pub mod sensing;
