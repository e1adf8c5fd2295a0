//! UART0 of QEMU's mps2-an386 board (an ARM CMSDK APB UART at 0x4000_4000, QEMU's first
//! `-serial`): the byte stream that carries the task frames to the robot and its report,
//! status and info frames back (docs/firmware.md, "Running"). Polled, no interrupts.

/// Base address of UART0.
const BASE: usize = 0x4000_4000;
/// Data register.
const DATA: usize = BASE;
/// State register: bit 0 TX buffer full, bit 1 RX buffer full.
const STATE: usize = BASE + 0x04;
/// Control register: bit 0 TX enable, bit 1 RX enable.
const CTRL: usize = BASE + 0x08;
/// Baud-rate divider (at least 16).
const BAUDDIV: usize = BASE + 0x10;

#[allow(unsafe_code)]
fn read(addr: usize) -> u32 {
    // SAFETY: one of UART0's word-sized device registers, always mapped on this board.
    unsafe { core::ptr::read_volatile(addr as *const u32) }
}

#[allow(unsafe_code)]
fn write(addr: usize, v: u32) {
    // SAFETY: as in `read`; writes have no effect on memory the program uses.
    unsafe { core::ptr::write_volatile(addr as *mut u32, v) }
}

/// Enables the transmitter and the receiver.
pub fn init() {
    write(BAUDDIV, 16);
    write(CTRL, 0b11);
}

/// The next received byte (waits for it).
pub fn read_byte() -> u8 {
    while read(STATE) & 0b10 == 0 {}
    (read(DATA) & 0xFF) as u8
}

/// Fills `buf` with received bytes.
pub fn read_exact(buf: &mut [u8]) {
    for b in buf {
        *b = read_byte();
    }
}

/// Sends `bytes`.
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read(STATE) & 0b01 != 0 {}
        write(DATA, u32::from(b));
    }
}
