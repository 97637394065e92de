//! The integration tests, one binary: each module is one area (as the files were
//! named before), the helpers shared by all in `common` (running the binary, the
//! default run), `gpu_support` (the GPU context, seeded inputs, the CI rule) and
//! `service_support` (a real `gridfuse serve` and an HTTP client).

mod common;
mod gpu_support;
mod service_support;

mod batch_bench;
mod batch_deploy;
mod batch_run;
mod cli_errors;
mod cli_help;
mod cli_map;
mod docs_keys;
mod eval_suite;
mod eval_world_gen;
mod explorer_coverage;
mod first_use;
mod front_end_parity;
mod fusion_cpu;
mod fusion_parallel;
mod fuzz_parsers;
mod gpu_batch;
mod gpu_four_boxes;
mod gpu_fusion;
mod gpu_network;
mod gpu_shaders;
mod ir_sensor;
mod ism_cli;
mod ism_eval;
mod ism_model_file;
mod ism_network;
mod ism_reproduce;
mod ism_training_set;
mod map_quality;
mod metrics_map;
mod odometry_calibration_file;
mod odometry_recalibration;
mod odometry_umbmark;
mod odometry_umbmark_cli;
mod odometry_wheel_model;
mod output_atomic;
mod output_compare;
mod output_npy;
mod output_png;
mod output_ros_map;
mod real_robot;
mod refine;
mod robots;
mod robustness;
mod ros_bags;
mod run_log;
mod service_api;
mod service_bad_bodies;
mod service_load;
mod service_page_browser;
mod service_restart;
mod simulator;
mod stop_repeats;
mod world_file;
mod world_index;
