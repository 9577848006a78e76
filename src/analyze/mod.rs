pub mod roll;
pub mod datalink;
pub mod mems;
