fn main() {
    // sets LOG_INDEX_DIR and COPPER_CFG_FEATURES for the proc-macros (required)
    cu29_build::setup();
}
