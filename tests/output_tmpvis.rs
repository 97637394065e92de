use gridfuse::output::*;
#[test]
fn vis() {
    let out = std::path::Path::new("/tmp/gf_vis");
    std::fs::create_dir_all(out).unwrap();
    let all: String = (32u8..127).map(|c| c as char).collect();
    let mut img = GreyImage::new(620, 60, 255);
    img.draw_text(4, 4, &all[..48], 2, 0);
    img.draw_text(4, 30, &all[48..], 2, 0);
    write_png(out.join("font.png"), &img).unwrap();
    // maps
    let (c, r) = (200usize, 150usize);
    let mut dirs = vec![];
    for (k, name) in ["bayes", "pim-tan", "pim-odds"].iter().enumerate() {
        let probs: Vec<f32> = (0..c*r).map(|i| { let (x,y)=(i%c, i/c); if y < 20 { 0.95 } else if x < 50 { 0.2 + 0.1*k as f32 } else { 0.5 } }).collect();
        let d = out.join(name);
        std::fs::create_dir_all(&d).unwrap();
        write_map_png(d.join("map.png"), &probs, c, r).unwrap();
        std::fs::write(d.join("metrics.json"), format!(r#"{{"rule":"{name}","accuracy":0.9{k}1,"roc_auc":0.95,"iou_occupied":0.4,"brier":0.08,"martin_moravec":12345.6,"coverage":0.87,"stops_fused":990,"stops_skipped":10,"mean_pose_error_mm":3.2}}"#)).unwrap();
        dirs.push(d);
    }
    let md = gridfuse::cli::compare::compare(&dirs, &out.join("cmp.png"), None).unwrap();
    println!("{md}");
}
