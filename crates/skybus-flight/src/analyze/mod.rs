pub mod datalink;
pub mod identification;
pub mod ins;
pub mod mems;
pub mod roll;
pub mod sensing;
pub mod stability;
pub mod sun_sensor;
