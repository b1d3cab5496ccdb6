//! Recording logs (`reclog::read_all`): any file is either refused with an error naming it, or
//! read into records that, written again by `LogWriter` under the same header, read back to the
//! same records (compared through `Debug`, so that NaN payloads compare equal).

#![no_main]

use handeye_contract::reclog::{self, Item, LogWriter};
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;

fn path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("handeye-fuzz-{}-{name}.hel", std::process::id()))
}

fuzz_target!(|data: &[u8]| {
    let input = path("in");
    std::fs::write(&input, data).expect("writing the input");
    match reclog::read_all(&input) {
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(&input.display().to_string()), "{msg}");
        }
        Ok(rec) => {
            let again = path("again");
            let mut w = LogWriter::create(&again, &rec.header).expect("creating the copy");
            for r in &rec.records {
                if !matches!(r.item, Item::End(_)) {
                    w.push(r);
                }
            }
            w.flush().expect("writing the copy");
            drop(w);
            let back = reclog::read_all(&again).expect("our own file reads back");
            let ours: Vec<_> = rec
                .records
                .iter()
                .filter(|r| !matches!(r.item, Item::End(_)))
                .map(|r| format!("{r:?}"))
                .collect();
            let theirs: Vec<_> = back.records.iter().map(|r| format!("{r:?}")).collect();
            assert_eq!(ours, theirs);
            // The copy is written in this build's layouts: its header declares this build's
            // contract and kinds, and keeps everything else.
            let mut expected = rec.header.clone();
            expected.contract_version = back.header.contract_version;
            expected.kinds = back.header.kinds.clone();
            assert_eq!(format!("{:?}", back.header), format!("{expected:?}"));
        }
    }
});
