//! The JR3 IDM firmware parser on any bytes: never a panic; a file that parses yields as
//! many records and instructions as it counted, every instruction inside program memory at
//! the addresses its record gives.
#![no_main]

use kraken_hal::jr3::Firmware;
use kraken_hal::jr3::idm::MemoryKind;
use kraken_hal::jr3::regs::PROGRAM_WORDS;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(fw) = Firmware::parse(data) else { return };
    assert_eq!(fw.records().count(), fw.record_count());
    assert_eq!(fw.program_words().count(), fw.program_word_count());
    let program: usize =
        fw.records().filter(|r| r.kind == MemoryKind::Program).map(|r| usize::from(r.words())).sum();
    let data_words: usize =
        fw.records().filter(|r| r.kind == MemoryKind::Data).map(|r| usize::from(r.words())).sum();
    assert_eq!(program, fw.program_word_count());
    assert_eq!(data_words, fw.data_word_count());
    let mut words = fw.program_words();
    for r in fw.records().filter(|r| r.kind == MemoryKind::Program) {
        for k in 0..r.words() {
            let w = words.next().expect("as many words as the records say");
            assert_eq!(usize::from(w.address), usize::from(r.address) + usize::from(k));
            assert!(usize::from(w.address) < PROGRAM_WORDS);
            assert!(w.word24() < 1 << 24);
        }
    }
});
