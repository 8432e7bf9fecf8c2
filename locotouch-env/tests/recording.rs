//! The recording format: round trips, and malformed lines named by number and field.

#![allow(clippy::unwrap_used)]

use locotouch_env::EnvError;
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingReader, RecordingWriter};
use locotouch_tactile::{ObjectShape, TaxelMap};

const HEADER: &str = r#"{"format":"locotouch-recording","version":1,"sensor":"go1_back_17x13","object":{"shape":"cylinder","radius":0.05,"length":0.30,"mass":1.0},"rate_hz":100.0}"#;

fn frame_line(extra: &str) -> String {
    let bits: String = (0..221)
        .map(|i| if i % 7 == 0 { '1' } else { '0' })
        .collect();
    format!(r#"{{"t":0.01,"object_in_base":[0.01,0,0.143,1,0,0,0],"taxels":"{bits}"{extra}}}"#)
}

#[test]
fn the_issue_header_and_a_frame_parse() {
    let text = format!(
        "{HEADER}\n{}\n{}\n",
        frame_line(""),
        frame_line(r#","foot_contact":[true,false,1,0],"cmd":[0.3,0,0]"#)
    );
    let mut r = RecordingReader::new(text.as_bytes()).unwrap();
    assert_eq!(
        r.header().object,
        ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.30
        }
    );
    assert_eq!(r.header().mass_kg, 1.0);
    assert_eq!(r.header().grid(), (17, 13));
    let f1 = r.next().unwrap().unwrap();
    assert_eq!(f1.taxels.count_active(), 32);
    assert!(f1.taxels.get0(0, 0) && !f1.taxels.get0(0, 1));
    let f2 = r.next().unwrap().unwrap();
    assert_eq!(f2.foot_contact, Some([true, false, true, false]));
    assert_eq!(f2.cmd, Some([0.3, 0.0, 0.0]));
    assert!(r.next().is_none());
}

#[test]
fn writing_and_reading_round_trips() {
    let header = RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: ObjectShape::Box {
            size_m: [0.1, 0.05, 0.08],
        },
        mass_kg: 0.7,
        rate_hz: 50.0,
    };
    let mut map = TaxelMap::zeros(17, 13);
    map.bits_mut()[100] = true;
    let frame = RecordedFrame {
        t_s: 0.02,
        object_in_base: [0.0, 0.01, 0.14, 0.9, 0.1, 0.0, 0.0],
        taxels: map,
        q: Some([0.1; 12]),
        dq: None,
        q_target: Some([0.2; 12]),
        base_ang_vel: Some([0.0, 0.1, 0.0]),
        gravity: None,
        base_lin_vel: None,
        foot_contact: Some([true; 4]),
        cmd: None,
    };
    let mut w = RecordingWriter::new(Vec::new(), &header).unwrap();
    w.write(&frame).unwrap();
    w.write(&frame).unwrap();
    let bytes = w.finish().unwrap();
    let r = RecordingReader::new(bytes.as_slice()).unwrap();
    assert_eq!(r.header(), &header);
    let frames: Vec<RecordedFrame> = r.map(|f| f.unwrap()).collect();
    assert_eq!(frames, vec![frame.clone(), frame]);
}

fn error_of(text: &str) -> (usize, String) {
    let result =
        RecordingReader::new(text.as_bytes()).and_then(|r| r.collect::<Result<Vec<_>, _>>());
    match result {
        Err(EnvError::Recording { line, field, .. }) => (line, field),
        other => panic!("expected a recording error, got {other:?}"),
    }
}

#[test]
fn malformed_lines_are_named_by_line_and_field() {
    let good = frame_line("");
    assert_eq!(error_of(""), (1, "-".into()));
    assert_eq!(
        error_of(&HEADER.replace("\"version\":1", "\"version\":2")),
        (1, "version".into())
    );
    assert_eq!(
        error_of(&HEADER.replace(",\"mass\":1.0", "")),
        (1, "object.mass".into())
    );
    assert_eq!(
        error_of(&HEADER.replace("cylinder", "cone")),
        (1, "object".into())
    );
    assert_eq!(
        error_of(&format!("{HEADER}\n{good}\n{{\"t\":0.02}}\n")),
        (3, "object_in_base".into())
    );
    assert_eq!(
        error_of(&format!(
            "{HEADER}\n{}\n",
            good.replace("[0.01,0,0.143,1,0,0,0]", "[0.01,0,0.143]")
        )),
        (2, "object_in_base".into())
    );
    assert_eq!(
        error_of(&format!(
            "{HEADER}\n{}\n",
            good.replace("\"taxels\":\"1", "\"taxels\":\"2")
        )),
        (2, "taxels".into())
    );
    assert_eq!(
        error_of(&format!(
            "{HEADER}\n{}\n",
            good.replace("\"taxels\":\"1", "\"taxels\":\"")
        )),
        (2, "taxels".into())
    );
    assert_eq!(
        error_of(&format!("{HEADER}\n{}\n", frame_line(r#","q":[1,2,3]"#))),
        (2, "q".into())
    );
    assert_eq!(
        error_of(&format!("{HEADER}\n{}\n", frame_line(r#","speed":3"#))),
        (2, "speed".into())
    );
    assert_eq!(
        error_of(&format!("{HEADER}\n{good}\nnot json\n")),
        (3, "-".into())
    );
}
