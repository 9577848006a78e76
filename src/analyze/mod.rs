pub mod datalink;
pub mod identification;
pub mod mems;
pub mod roll;
pub mod sensing;
