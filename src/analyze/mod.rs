pub mod roll;
pub mod datalink;
