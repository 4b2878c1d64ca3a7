//! The damper tested message by message with iziman's harness: the requests it would receive in
//! the plug-in demo walk are recorded once, then replayed into it; no process is started.

use custom_controller::KneeDamper;
use iziman::sdk::harness::{load, record_requests, replay, save};
use iziman::sdk::{Agent, ControllerAgent, JointMask, Msg, RunConfig, coords_of, load_config};

fn demo() -> RunConfig {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/plugin-demo.toml");
    let mut cfg = load_config(std::path::Path::new(path)).expect("plugin-demo.toml");
    cfg.gait.steps = 2;
    cfg
}

#[test]
fn the_damper_commands_its_knee_part_of_the_way() {
    let cfg = demo();
    let inputs = record_requests(&cfg, "knee-damper").expect("record");
    assert!(inputs.len() > 20, "a two-step walk asks the damper at least once a frame");

    // Recorded inputs survive a round trip through a file.
    let dir = std::env::temp_dir().join(format!("custom-controller-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("requests.jsonl");
    save(&file, &inputs).unwrap();
    assert!(load(&file).unwrap() == inputs, "the recorded requests changed through the file");
    std::fs::remove_dir_all(&dir).unwrap();

    let model = cfg.model();
    let mut agent = ControllerAgent::new("knee-damper", KneeDamper::new(model.clone(), 0.5));
    let outputs = replay(&mut agent as &mut dyn Agent, &inputs);
    assert_eq!(outputs.len(), inputs.len());
    let mut commanded = 0;
    for (input, output) in inputs.iter().zip(&outputs) {
        let (Msg::Request(req), Ok(Some(Msg::Command(cmd)))) = (input, &output.result) else {
            panic!("input {} got {:?}", output.input, output.result);
        };
        assert_eq!((cmd.frame, cmd.attempt), (req.task.frame, req.task.attempt));
        let mask = JointMask(cmd.mask);
        // Never a joint it does not claim, never one that is not searched.
        assert_eq!(mask.0 & !req.claims, 0);
        assert_eq!(mask.0 & !req.active, 0);
        for j in mask.joints() {
            commanded += 1;
            let memory = coords_of(&model.walker, &req.task.memory_pose(), j)[0];
            let want = req.context[j.index()][0];
            let got = cmd.coords[j.index()][0];
            assert!((got - (memory + 0.5 * (want - memory))).abs() < 1e-12);
        }
    }
    assert!(commanded > 0, "the right knee is searched in every right-support and swing frame");
}
